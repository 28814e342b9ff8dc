"""Registration: move a grid between the egocentric frames of two agent poses (jax, one grid).

A grid of shape (H, W, K) "at pose p" is egocentric to p = (x, y, yaw) in the world: its cell
(H//2, W//2) is centred on (x, y), row 0 lies ahead, column 0 to the left (rsmp_jax.frames).
Grids may have any size: the common frame of an episode is a larger canvas at the first pose.

- `cells_to_world(pose, cells, shape, res)`: (..., 2) (row, col) -> (..., 2) world (x, y);
  `cell_centres_world(pose, shape, res)` -> (H, W, 2) for every cell of a grid;
  `world_to_cells(pose, points, shape, res)` the inverse, to fractional (row, col).
- `source_cells(src_pose, dst_pose, src_shape, dst_shape, res)` -> (Hd, Wd, 2) fractional
  (row, col) in the source grid of every destination cell centre (a rotation + translation).
- `bilinear(grid, cells, fill)`: sample grid (Hs, Ws, K) at fractional cells (..., 2); corners
  outside the grid read `fill` (K,) (uniform for probabilities, 0 for seen-weights). Bilinear
  weights sum to 1, so distributions stay distributions.
- `warp(grid, src_pose, dst_pose, dst_shape, res, fill)` = bilinear(grid, source_cells(...)).
Poses are world (x, y, yaw) in metres and radians; res is metres per cell, shared by both grids.
"""

import jax.numpy as jnp


def cells_to_world(pose, cells: jnp.ndarray, shape: tuple, res: float) -> jnp.ndarray:
    """(..., 2) (row, col) of a grid of `shape` egocentric to `pose` -> (..., 2) world (x, y)."""
    h, w = shape
    xb, yb = (h // 2 - cells[..., 0]) * res, (w // 2 - cells[..., 1]) * res
    pose = jnp.asarray(pose, jnp.float32)
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    return jnp.stack([pose[0] + c * xb - s * yb, pose[1] + s * xb + c * yb], axis=-1)


def cell_centres_world(pose, shape: tuple, res: float) -> jnp.ndarray:
    """(H, W, 2) world (x, y) of the cell centres of a grid of `shape` egocentric to `pose`."""
    rows, cols = jnp.meshgrid(jnp.arange(shape[0], dtype=jnp.float32), jnp.arange(shape[1], dtype=jnp.float32),
                              indexing="ij")
    return cells_to_world(pose, jnp.stack([rows, cols], axis=-1), shape, res)


def world_to_cells(pose, points: jnp.ndarray, shape: tuple, res: float) -> jnp.ndarray:
    """(..., 2) world (x, y) -> (..., 2) fractional (row, col) in a grid of `shape` egocentric to `pose`."""
    h, w = shape
    pose = jnp.asarray(pose, jnp.float32)
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    dx, dy = points[..., 0] - pose[0], points[..., 1] - pose[1]
    return jnp.stack([h // 2 - (c * dx + s * dy) / res, w // 2 - (-s * dx + c * dy) / res], axis=-1)


def source_cells(src_pose, dst_pose, src_shape: tuple, dst_shape: tuple, res: float) -> jnp.ndarray:
    return world_to_cells(src_pose, cell_centres_world(dst_pose, dst_shape, res), src_shape, res)


def bilinear(grid: jnp.ndarray, cells: jnp.ndarray, fill: jnp.ndarray) -> jnp.ndarray:
    hs, ws, k = grid.shape
    flat = grid.reshape(hs * ws, k)
    r0, c0 = jnp.floor(cells[..., 0]), jnp.floor(cells[..., 1])
    fr, fc = (cells[..., 0] - r0)[..., None], (cells[..., 1] - c0)[..., None]
    r0, c0 = r0.astype(jnp.int32), c0.astype(jnp.int32)

    def tap(r, c):
        inside = ((r >= 0) & (r < hs) & (c >= 0) & (c < ws))[..., None]
        return jnp.where(inside, flat[jnp.clip(r, 0, hs - 1) * ws + jnp.clip(c, 0, ws - 1)], fill)

    return ((1 - fr) * ((1 - fc) * tap(r0, c0) + fc * tap(r0, c0 + 1))
            + fr * ((1 - fc) * tap(r0 + 1, c0) + fc * tap(r0 + 1, c0 + 1)))


def warp(grid, src_pose, dst_pose, dst_shape: tuple, res: float, fill) -> jnp.ndarray:
    cells = source_cells(src_pose, dst_pose, grid.shape[:2], dst_shape, res)
    return bilinear(grid, cells, jnp.asarray(fill, grid.dtype))
