"""The agent's map canvas: one world-aligned grid over the house, what the agent plans on.

The canvas is a grid of (S, S) cells of `config.resolution` metres (MapConfig with canvas_size S),
egocentric to the canvas pose (the house's centre, yaw 0: rsmp_jax.mapping.registration's frame, so
row 0 lies towards +x): it only fixes where the map's memory sits, and carries nothing of the house.
- accumulation: `rsmp_jax.mapping.accumulator` with that canvas pose as its origin; `accumulated`
  reads its canvas as probabilities (S, S, C) and an observed mask (S, S) bool;
- predictions: `paste(grid, cover, ego, pose, ...)` warps an egocentric grid (H, W, K) (a map
  predictor's output at `pose`) into the canvas, replacing the pasted channels where it lands;
  cover (S, S) float32 in [0, 1] is where any prediction landed;
- the oracle: `true_map(scene, target, ...)` the scene's free space and target under each cell.
`to_cell` / `to_world` convert world (x, y) metres and canvas (row, col) cells.
"""

import functools

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import FREE_SPACE
from rsmp_jax.mapping import accumulator
from rsmp_jax.mapping.config import MapConfig
from rsmp_jax.mapping.ground_truth import ground_truth_crop
from rsmp_jax.mapping.registration import warp
from rsmp_jax.sim.agent import obstacles


def canvas_pose(scene) -> np.ndarray:
    """(3,) the canvas's pose: the centre of the scene's grid, yaw 0."""
    width, height = scene.size_m
    return np.array([width / 2, height / 2, 0.0], np.float32)


def to_cell(origin, xy, config: MapConfig) -> tuple:
    """World (x, y) -> the canvas (row, col) cell holding it (may lie outside the canvas); numpy, the
    inverse of `to_world` (registration.world_to_cells, rounded)."""
    h, w = config.canvas_shape
    c, s = np.cos(origin[2]), np.sin(origin[2])
    dx, dy = xy[0] - origin[0], xy[1] - origin[1]
    return (int(np.round(h // 2 - (c * dx + s * dy) / config.resolution)),
            int(np.round(w // 2 - (-s * dx + c * dy) / config.resolution)))


def to_world(origin, cells, config: MapConfig) -> np.ndarray:
    """(..., 2) canvas (row, col) -> (..., 2) world (x, y) of the cell centres; numpy
    (registration.cells_to_world)."""
    h, w = config.canvas_shape
    cells = np.asarray(cells, float)
    xb, yb = (h // 2 - cells[..., 0]) * config.resolution, (w // 2 - cells[..., 1]) * config.resolution
    c, s = np.cos(origin[2]), np.sin(origin[2])
    return np.stack([origin[0] + c * xb - s * yb, origin[1] + s * xb + c * yb], axis=-1)


step = jax.jit(accumulator.step, static_argnums=3)


@functools.partial(jax.jit, static_argnums=2)
def accumulated(state, target, config: MapConfig):
    """-> (free (S, S), target (S, S), observed (S, S) bool): the accumulated canvas's probabilities of
    free space and of class `target`, and where it was observed."""
    free = jnp.exp(state.log_canvas[..., FREE_SPACE])
    return free, jnp.exp(jnp.take(state.log_canvas, target, axis=-1)), state.seen_canvas >= config.observed_threshold


@functools.partial(jax.jit, static_argnums=(5,))
def paste(grid, cover, ego, pose, origin, config: MapConfig):
    """Warp ego (H, W, K) at `pose` into the canvas; -> (grid (S, S, K) with it pasted where its
    interpolation weight is > 0.5, cover (S, S) updated)."""
    stacked = jnp.concatenate([ego, jnp.ones(ego.shape[:2] + (1,), ego.dtype)], axis=-1)
    warped = warp(stacked, pose, origin, config.canvas_shape, config.resolution, jnp.zeros(stacked.shape[-1]))
    weight = warped[..., -1:]
    lands = weight > 0.5
    grid = jnp.where(lands, warped[..., :-1] / jnp.maximum(weight, 1e-6), grid)
    return grid, jnp.maximum(cover, jnp.where(lands[..., 0], 1.0, 0.0))


def true_map(scene, target: int, origin, config: MapConfig) -> tuple:
    """-> (free (S, S), target (S, S)) float32 in {0, 1}: the oracle's map, read from the scene cell under
    each canvas cell's centre: free where nothing blocks the agent within one scene cell (rsmp_jax.sim.agent.obstacles: a
    doorway's lintel does not), target where the scene is labelled `target`."""
    full = MapConfig(map_size=config.canvas_size, resolution=config.resolution, canvas_size=config.canvas_size)
    # obstacles grown by one scene cell first, so that thin ones (a door leaf is one 0.05 m cell) are not
    # missed by the canvas's coarser cell centres
    grown = cv2.dilate(obstacles(scene).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    codes = np.where(grown, 1, 0) + 2 * (scene.labels == target)
    crop = np.asarray(ground_truth_crop(jnp.asarray(codes), float(scene.resolution), jnp.asarray(origin), full))
    # outside the scene the crop reads 0 (void): blocked there
    inside = np.asarray(ground_truth_crop(jnp.ones(scene.shape, jnp.int32), float(scene.resolution),
                                          jnp.asarray(origin), full)) > 0
    return (inside & (crop % 2 == 0)).astype(np.float32), (crop >= 2).astype(np.float32)


def initial(origin, config: MapConfig, num_classes: int):
    """The accumulator's state, with nothing seen, centred on the canvas pose."""
    return accumulator.init(origin, config, num_classes)


def fits(scene, config: MapConfig) -> bool:
    """Whether the whole scene lies inside the canvas (with the accumulator's window margin)."""
    return max(scene.size_m) <= (config.canvas_size - 2) * config.resolution


