"""The map accumulator: an (init, step) process over a frozen pytree state, and whole episodes.

One step takes a frame and returns the accumulated egocentric map at that step:
  depth + semantic -> `projection.point_cells` -> `pooling.pool_labels` (step grid at the pose)
  -> `registration.warp` into the canvas (the common frame: canvas_size^2 cells egocentric to
  the first pose) -> `bayes.bayes_update` -> `warp` back into the current egocentric frame.
Each step grid is interpolated once into the canvas and the canvas once out, so maps do not
blur as the episode goes on. Cells the agent's window leaves and re-enters keep their evidence
while they stay on the canvas. A step reads and writes only the window of the canvas around the
agent (`config.window_size`, 96 cells for a 64-cell map): outside it the registered observation
is uniform, which leaves a normalised product unchanged, so a step costs the same on any canvas.

State (`AccumulatorState`, frozen dataclass registered as a pytree):
  log_canvas (Hc, Wc, C) float32  normalised log-probabilities in the canvas frame
  seen_canvas (Hc, Wc) float32    largest interpolated seen-weight so far, in [0, 1]
  origin (3,) float32             the first pose (x, y, yaw), world metres / radians
Frame (dict of arrays, one step): depth (h, w) m, semantic (h, w) int class ids, pose (3,)
  world (x, y, yaw). Camera (dict, fixed over an episode): intrinsics (3, 3) pinhole K,
  cam_to_body (4, 4) optical -> body.
Output per step: observed (H, W) bool (interpolated seen-weight >= config.observed_threshold)
  and map (H, W, C) float32 probabilities, exactly uniform where not observed (the evidence an
  edge cell gets from interpolation below the threshold is dropped, so map and mask agree).

`accumulate_episode(frames, camera, config)`: frames with a leading time axis T -> maps
(T, H, W, C), observed (T, H, W); lax.scan over the steps.
`accumulate_episodes`: the same, jit-compiled and vmapped over a leading episode axis B of both
frames and camera (config and num_classes static).
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp

from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.mapping.bayes import bayes_update, uniform_log
from rsmp_jax.mapping.config import MapConfig
from rsmp_jax.mapping.pooling import pool_labels
from rsmp_jax.mapping.projection import point_cells
from rsmp_jax.mapping.registration import cells_to_world, warp, world_to_cells


@functools.partial(jax.tree_util.register_dataclass, data_fields=["log_canvas", "seen_canvas", "origin"],
                   meta_fields=[])
@dataclasses.dataclass(frozen=True)
class AccumulatorState:
    log_canvas: jnp.ndarray
    seen_canvas: jnp.ndarray
    origin: jnp.ndarray


def init(origin_pose, config: MapConfig, num_classes: int = NUM_CLASSES) -> AccumulatorState:
    return AccumulatorState(log_canvas=uniform_log(config.canvas_shape + (num_classes,)),
                            seen_canvas=jnp.zeros(config.canvas_shape, jnp.float32),
                            origin=jnp.asarray(origin_pose, jnp.float32))


def observe(frame: dict, camera: dict, config: MapConfig, num_classes: int = NUM_CLASSES):
    """One frame -> (step grid (H, W, C), seen (H, W)) egocentric to the frame's pose."""
    cells = point_cells(frame["depth"], camera["intrinsics"], camera["cam_to_body"], config)
    return pool_labels(cells, frame["semantic"].reshape(-1), config, num_classes)


def _with_seen(probs, seen, num_classes):
    """Probabilities and the seen-weight warped together as C + 1 channels, with their fill."""
    fill = jnp.concatenate([jnp.full((num_classes,), 1.0 / num_classes), jnp.zeros((1,))])
    return jnp.concatenate([probs, seen[..., None]], axis=-1), fill


def _window(state: AccumulatorState, pose, config: MapConfig):
    """Top-left canvas cell (r0, c0) of the window centred on `pose`, kept inside the canvas, and
    the window's own pose (its centre cell's world position, the canvas's yaw)."""
    n, (hc, wc) = config.window_size, config.canvas_shape
    centre = jnp.round(world_to_cells(state.origin, jnp.asarray(pose, jnp.float32)[:2], config.canvas_shape,
                                      config.resolution)).astype(jnp.int32)
    r0, c0 = jnp.clip(centre[0] - n // 2, 0, hc - n), jnp.clip(centre[1] - n // 2, 0, wc - n)
    xy = cells_to_world(state.origin, jnp.stack([r0 + n // 2, c0 + n // 2]).astype(jnp.float32),
                        config.canvas_shape, config.resolution)
    return r0, c0, jnp.concatenate([xy, state.origin[2:]])


def step(state: AccumulatorState, frame: dict, camera: dict, config: MapConfig):
    num_classes = state.log_canvas.shape[-1]
    n = config.window_size
    grid, seen = observe(frame, camera, config, num_classes)
    # Outside the step grid's footprint the registered observation is uniform, a no-op for Bayes:
    # only the canvas window around the agent is read and written (cost independent of canvas size).
    r0, c0, window_pose = _window(state, frame["pose"], config)
    log_window = jax.lax.dynamic_slice(state.log_canvas, (r0, c0, 0), (n, n, num_classes))
    seen_window = jax.lax.dynamic_slice(state.seen_canvas, (r0, c0), (n, n))
    stacked, fill = _with_seen(grid, seen, num_classes)
    registered = warp(stacked, frame["pose"], window_pose, (n, n), config.resolution, fill)
    log_window = bayes_update(log_window, registered[..., :num_classes])
    seen_window = jnp.maximum(seen_window, registered[..., num_classes])
    state = AccumulatorState(log_canvas=jax.lax.dynamic_update_slice(state.log_canvas, log_window, (r0, c0, 0)),
                             seen_canvas=jax.lax.dynamic_update_slice(state.seen_canvas, seen_window, (r0, c0)),
                             origin=state.origin)
    stacked, fill = _with_seen(jnp.exp(log_window), seen_window, num_classes)
    ego = warp(stacked, window_pose, frame["pose"], config.map_shape, config.resolution, fill)
    observed = ego[..., num_classes] >= config.observed_threshold
    probs = ego[..., :num_classes] / ego[..., :num_classes].sum(-1, keepdims=True)
    return state, (jnp.where(observed[..., None], probs, 1.0 / num_classes), observed)


def accumulate_episode(frames: dict, camera: dict, config: MapConfig, num_classes: int = NUM_CLASSES):
    state = init(frames["pose"][0], config, num_classes)
    return jax.lax.scan(lambda s, f: step(s, f, camera, config), state, frames)[1]


accumulate_episodes = jax.jit(jax.vmap(accumulate_episode, in_axes=(0, 0, None, None)), static_argnums=(2, 3))
