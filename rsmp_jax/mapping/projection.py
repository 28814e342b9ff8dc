"""Ground projection: one depth image -> 3D points -> egocentric map cells (jax, one frame).

Contract (vmap for batches):
- `backproject(depth, intrinsics)`: depth (h, w) z-depth in metres along the optical axis,
  intrinsics K (3, 3) -> points (h, w, 3) in the camera optical frame (x right, y down, z forward).
  Pixel (v, u) (row, column) is the ray through the pixel centre (u + 0.5, v + 0.5), the
  convention of `frames.intrinsics_from_hfov` (principal point at w / 2, h / 2 = the image centre).
- `to_body(points, cam_to_body)`: (..., 3) optical-frame points, 4x4 optical -> body transform (any
  6-DoF pose of the camera on the robot) -> (..., 3) body-frame points (x forward, y left, z up, metres).
- `point_cells(depth, intrinsics, cam_to_body, config)`: (h * w,) int32 flat egocentric cell index
  `row * W + col` of every pixel, or `H * W` ("dropped") where the pixel is no return (depth NaN,
  inf, <= 0, or outside [depth_min, depth_max]), its point lies outside the height band
  [height_min, height_max] (body z, metres above the floor), or outside the map.
  Body point (x, y) lands in cell (round(H//2 - x/res), round(W//2 - y/res)) (rsmp_jax.frames).
"""

import jax.numpy as jnp

from rsmp_jax.mapping.config import MapConfig


def backproject(depth: jnp.ndarray, intrinsics: jnp.ndarray) -> jnp.ndarray:
    h, w = depth.shape
    v, u = jnp.meshgrid(jnp.arange(h, dtype=jnp.float32) + 0.5, jnp.arange(w, dtype=jnp.float32) + 0.5,
                        indexing="ij")
    k = intrinsics.astype(jnp.float32)
    x = (u - k[0, 2] - k[0, 1] * (v - k[1, 2]) / k[1, 1]) / k[0, 0]  # k[0, 1] is the (usually zero) skew
    y = (v - k[1, 2]) / k[1, 1]
    return jnp.stack([x * depth, y * depth, depth], axis=-1)


def to_body(points: jnp.ndarray, cam_to_body: jnp.ndarray) -> jnp.ndarray:
    t = cam_to_body.astype(jnp.float32)
    return points @ t[:3, :3].T + t[:3, 3]


def point_cells(depth: jnp.ndarray, intrinsics: jnp.ndarray, cam_to_body: jnp.ndarray,
                config: MapConfig) -> jnp.ndarray:
    h_map, w_map = config.map_shape
    depth = depth.astype(jnp.float32)
    has_return = jnp.isfinite(depth) & (depth > 0) & (depth >= config.depth_min) & (depth <= config.depth_max)
    safe_depth = jnp.where(has_return, depth, 1.0)  # keeps NaN/inf out of the arithmetic below
    body = to_body(backproject(safe_depth, intrinsics), cam_to_body).reshape(-1, 3)
    row = jnp.floor(h_map // 2 - body[:, 0] / config.resolution + 0.5).astype(jnp.int32)
    col = jnp.floor(w_map // 2 - body[:, 1] / config.resolution + 0.5).astype(jnp.int32)
    keep = (has_return.reshape(-1) & (body[:, 2] >= config.height_min) & (body[:, 2] <= config.height_max)
            & (row >= 0) & (row < h_map) & (col >= 0) & (col < w_map))
    return jnp.where(keep, row * w_map + col, h_map * w_map)
