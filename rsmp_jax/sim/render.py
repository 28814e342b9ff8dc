"""The RGB-D-semantic pinhole camera: exact ray casting through a Scene's 2.5D cells (jax).

API
- `Camera(width=128, height=128, hfov=pi/2, height_m=1.25, pitch=0.0, max_depth=10.0)`: a frozen,
  hashable description (radians, metres; pitch > 0 looks down). `camera.intrinsics()` is K (3, 3)
  with pixel (v, u) the ray through (u + 0.5, v + 0.5); `frames.camera_to_body(height_m, pitch)`
  its extrinsics.
- `render(scene, poses, camera, lighting=1.0, palette=PALETTE, with_rgb=True)`: poses (N, 3) world
  (x, y, yaw) of the body (or one (3,) pose) -> dict of numpy arrays, leading axis N (absent for
  one pose): "rgb" (N, h, w, 3) uint8, "depth" (N, h, w) float32 z-depth in metres (0 = no return:
  nothing within range, or z-depth > max_depth), "semantic" (N, h, w) uint8 class ids (floor and
  ceiling: free_space; no return: void), and "overflow" (N,) bool (a ray met more than
  `max_segments` (16) runs of solids, so the far ones are missing; generated houses need <= 10).
  with_rgb=False skips texturing and shading (depth and semantics only, for map datasets).
  Any Scene renders (hand-built ones too; `palette` may carry extra material rows); cells
  outside the scene are black void walls.
- `render_arrays(scene)` (the padded device arrays, cached per scene) and
  `render_fn(camera, resolution, max_segments=16, per_ray=False, with_rgb=True)` (cached) give
  fn(arrays, poses (N, 3), lighting, palette) -> dict of jax arrays, jit-compiled and vmapped
  over poses, for callers that render many batches. Scenes are padded to at least 320 x 320
  cells, so one compilation per camera and batch size serves every generated house.

Method. The camera never rolls, so with zero pitch all pixels of an image column lie in one
vertical plane through the camera. Per plane, an exact 2D DDA walks the horizontal ray along its
major axis (two cells per grid line: before and after the one minor-axis crossing), reads each
cell's solid [bottoms, heights], and merges runs of equal solids into at most `max_segments`
segments, stopped by the first floor-to-ceiling cell. Segment [t0, t1] x [b, top] (t the
horizontal distance) is hit by exactly the pixel rays z(t) = h + slope t whose slope lies in
[min_t (b - h) / t, max_t (top - h) / t]; segments come in order of distance, so a pixel's hit
is the first such segment, unless the floor (z = 0) or ceiling is nearer. The label and
material are read at the hit point, so a pixel's back-projected point lies in a cell of its
label. With pitch != 0 a column is no longer one plane: every pixel then gets its own plane
(`per_ray=True`, exact but ~100x slower); the tests check both modes agree at zero pitch and
match a slow ray marcher. Colour: `materials.texture` at the hit's texture coordinates, then
`materials.shade` (sky + headlight Lambert, distance falloff, lighting level).
"""

import functools
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import FREE_SPACE, VOID
from rsmp_jax.frames import camera_to_body, intrinsics_from_hfov
from rsmp_jax.sim.materials import MATERIAL, PALETTE, shade, texture

# Scenes are padded to at least _MIN_CELLS x _MIN_CELLS (every generated house fits at 0.05 m) and
# to multiples of _BUCKET cells, so that one compiled renderer serves all scenes of a dataset.
_BUCKET, _MIN_CELLS = 64, 320


@dataclass(frozen=True)
class Camera:
    width: int = 128
    height: int = 128
    hfov: float = math.pi / 2
    height_m: float = 1.25
    pitch: float = 0.0
    max_depth: float = 10.0

    def intrinsics(self) -> np.ndarray:
        return intrinsics_from_hfov(self.width, self.height, self.hfov)


def _rays(camera: Camera):
    """Body-frame pixel rays (h, w): bearing (rad from body x to y), slope (dz per horizontal metre),
    and z-depth per horizontal metre."""
    k = camera.intrinsics()
    v, u = np.meshgrid(np.arange(camera.height) + 0.5, np.arange(camera.width) + 0.5, indexing="ij")
    optical = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    body = optical @ camera_to_body(camera.height_m, camera.pitch)[:3, :3].T  # optical z = 1 per ray
    horizontal = np.hypot(body[..., 0], body[..., 1])
    return np.arctan2(body[..., 1], body[..., 0]), body[..., 2] / horizontal, 1.0 / horizontal


@functools.lru_cache(maxsize=4)  # scenes hash by identity and are read-only
def render_arrays(scene) -> dict:
    """A Scene's arrays for the renderer, padded with void walls (see _MIN_CELLS, _BUCKET)."""
    hs, ws = scene.shape
    pad = ((0, max(_MIN_CELLS, hs + -hs % _BUCKET) - hs), (0, max(_MIN_CELLS, ws + -ws % _BUCKET) - ws))
    ceiling = np.float32(scene.ceiling_height)
    solid = np.stack([np.pad(scene.heights, pad, constant_values=ceiling), np.pad(scene.bottoms, pad)], axis=-1)
    looks = np.stack([np.pad(scene.labels.astype(np.int32), pad, constant_values=VOID),
                      np.pad(scene.material, pad, constant_values=MATERIAL["void"]),
                      np.pad(scene.floor_material, pad, constant_values=MATERIAL["void"])], axis=-1)
    return {"solid": jnp.asarray(solid),  # (Hs, Ws, 2) float32: top, bottom
            "looks": jnp.asarray(looks),  # (Hs, Ws, 3) int32: label, material, floor material
            "ceiling": jnp.asarray(ceiling)}


def _cell(arrays, x, y, res):
    """Integer (row, col) of world points and whether they lie inside the (padded) scene."""
    r, c = jnp.floor(y / res).astype(jnp.int32), jnp.floor(x / res).astype(jnp.int32)
    hs, ws = arrays["looks"].shape[:2]
    inside = (r >= 0) & (r < hs) & (c >= 0) & (c < ws)
    return jnp.clip(r, 0, hs - 1), jnp.clip(c, 0, ws - 1), inside


def _cells_along(x0, y0, cos_b, sin_b, res, reach):
    """Exact 2D DDA without sorting: the cells a horizontal ray from (x0, y0) passes within `reach`
    metres, in order, as (2 n,) arrays t_in, t_out (metres along the ray), x, y (a point inside
    each cell). The ray crosses the grid lines of its major axis (the larger of |cos|, |sin|) one
    per step and at most one minor line between two of them, so step i contributes two cells:
    before and after that minor crossing (the second empty when there is none)."""
    n = int(math.ceil(reach / res)) + 1
    major_is_x = jnp.abs(cos_b) >= jnp.abs(sin_b)
    a0, b0 = jnp.where(major_is_x, x0, y0), jnp.where(major_is_x, y0, x0)
    da, db = jnp.where(major_is_x, cos_b, sin_b), jnp.where(major_is_x, sin_b, cos_b)
    i = jnp.arange(n, dtype=jnp.float32)
    first = jnp.where(da > 0, jnp.floor(a0 / res) + 1.0, jnp.ceil(a0 / res) - 1.0)
    lines = (first + jnp.where(da > 0, i, -i)) * res
    t_line = jnp.minimum((lines - a0) / da, reach)  # |da| >= 1/sqrt(2): no division by zero
    t_start = jnp.concatenate([jnp.zeros(1), t_line[:-1]])
    b_start = b0 + t_start * db
    minor = (jnp.floor(b_start / res) + (db > 0)) * res  # the next minor line ahead
    safe_db = jnp.where(db == 0, 1.0, db)
    t_minor = jnp.where(db == 0, jnp.inf, (minor - b0) / safe_db)
    t_mid = jnp.clip(t_minor, t_start, t_line)
    t_in = jnp.stack([t_start, t_mid], axis=1).reshape(-1)
    t_out = jnp.stack([t_mid, t_line], axis=1).reshape(-1)
    mid = 0.5 * (t_in + t_out)
    return t_in, t_out, x0 + mid * cos_b, y0 + mid * sin_b


def _nth_true(flags, count):
    """Indices of the first `count` True entries of a 1-D bool array (clipped to its last index)."""
    rank = jnp.cumsum(flags)
    idx = jnp.searchsorted(rank, jnp.arange(1, count + 1), side="left", method="scan_unrolled")
    return jnp.minimum(idx, flags.shape[0] - 1)


def _shift(values, fill):
    """values[k - 1] at k (fill at 0)."""
    return jnp.concatenate([jnp.full((1,), fill, values.dtype), values[:-1]])


def _segments(arrays, x0, y0, cos_b, sin_b, res, reach, max_segments):
    """The solids along one horizontal ray from (x0, y0), merged into (max_segments,) runs of equal
    [bottom, top]: t0, t1 (horizontal metres), bottom, top, valid; plus whether runs were dropped."""
    t_in, t_out, x, y = _cells_along(x0, y0, cos_b, sin_b, res, reach)
    r, c, inside = _cell(arrays, x, y, res)
    ceiling = arrays["ceiling"]
    cell = arrays["solid"][r, c]
    top = jnp.where(inside, cell[:, 0], ceiling)
    bottom = jnp.where(inside, cell[:, 1], 0.0)
    # A zero-length cell (no minor crossing in its step) takes its predecessor's solid, so that
    # runs continue across it. (Splitting a run is never wrong, it only costs a segment.)
    zero = t_out <= t_in
    top, bottom = jnp.where(zero, _shift(top, 0.0), top), jnp.where(zero, _shift(bottom, 0.0), bottom)
    solid = (top > bottom) & (t_in < reach)
    full = solid & (bottom <= 0.0) & (top >= ceiling - 1e-4)
    stop = jnp.where(jnp.any(full), jnp.argmax(full), full.shape[0])
    solid = solid & (jnp.arange(full.shape[0]) <= stop)  # nothing beyond the first floor-to-ceiling cell
    prev_solid = _shift(solid, False)
    start = solid & ~(prev_solid & (_shift(top, 0.0) == top) & (_shift(bottom, 0.0) == bottom))
    next_start, next_solid = jnp.roll(start, -1).at[-1].set(False), jnp.roll(solid, -1).at[-1].set(False)
    end = solid & ~(next_solid & ~next_start)
    first, last = _nth_true(start, max_segments), _nth_true(end, max_segments)
    count = jnp.sum(start)
    valid = jnp.arange(max_segments) < count
    return {"t0": jnp.where(valid, t_in[first], jnp.inf), "t1": t_out[last], "bottom": bottom[first],
            "top": top[first], "valid": valid}, count > max_segments


def _cast_plane(arrays, pose, bearing, slopes, z_per_t, camera, res, reach, max_segments, palette, lighting, with_rgb):
    """Rays sharing one horizontal bearing (rad, body frame): slopes, z_per_t (J,) -> per-ray outputs."""
    x0, y0, yaw = pose[0], pose[1], pose[2]
    cos_b, sin_b = jnp.cos(yaw + bearing), jnp.sin(yaw + bearing)
    seg, overflow = _segments(arrays, x0, y0, cos_b, sin_b, res, reach, max_segments)
    h, ceiling = camera.height_m, arrays["ceiling"]
    # Segment [t0, t1] x [b, top] is hit by exactly the slopes in [min_t (b - h) / t, max_t (top - h) / t]
    # (t over [t0, t1]); segments are ordered by distance, so a ray's first hit is the first such one.
    t0, t1 = jnp.maximum(seg["t0"], 1e-6), seg["t1"]
    low = (seg["bottom"] - h) / jnp.where(seg["bottom"] < h, t0, t1)
    high = (seg["top"] - h) / jnp.where(seg["top"] > h, t0, t1)
    hit = seg["valid"] & (slopes[:, None] >= low) & (slopes[:, None] <= high)
    k = jnp.argmax(hit, axis=1)
    any_hit = jnp.any(hit, axis=1)
    s = jnp.where(slopes == 0, 1e-12, slopes)
    k_t0, k_b, k_top = seg["t0"][k], seg["bottom"][k], seg["top"][k]
    z0 = h + slopes * k_t0
    front = (z0 >= k_b) & (z0 <= k_top)
    t_obj = jnp.where(front, k_t0, jnp.where(z0 > k_top, (k_top - h) / s, (k_b - h) / s))
    t_obj = jnp.where(any_hit, t_obj, jnp.inf)
    slopes_safe = s
    t_plane = jnp.where(slopes < 0, -h / slopes_safe, jnp.where(slopes > 0, (ceiling - h) / slopes_safe, jnp.inf))
    on_plane = t_plane < t_obj
    t = jnp.minimum(t_obj, t_plane)
    returned = t <= reach
    t = jnp.where(returned, t, 0.0)

    # Where the hit lies: read label and material a hair inside the solid's cell.
    eps = 1e-4 * res
    t_look = jnp.clip(t + eps, seg["t0"][k] + eps, seg["t1"][k] - eps)
    t_look = jnp.where(on_plane, t, t_look)
    px, py, pz = x0 + t * cos_b, y0 + t * sin_b, h + slopes * t
    r, c, inside = _cell(arrays, x0 + t_look * cos_b, y0 + t_look * sin_b, res)
    looks = arrays["looks"][r, c]
    label = jnp.where(on_plane, FREE_SPACE, jnp.where(inside, looks[:, 0], VOID))
    ceiling_hit = on_plane & (slopes > 0)
    material = jnp.where(on_plane, jnp.where(ceiling_hit, MATERIAL["ceiling"], looks[:, 2]),
                         jnp.where(inside, looks[:, 1], MATERIAL["void"]))
    depth = t * z_per_t
    has_depth = returned & (depth <= camera.max_depth)
    out = {"depth": jnp.where(has_depth, depth, 0.0).astype(jnp.float32),
           "semantic": jnp.where(returned, label, VOID).astype(jnp.uint8), "overflow": overflow}
    if with_rgb:
        rgb = _colour(palette, lighting, material, (px, py, pz), ~on_plane & front, on_plane, ceiling_hit,
                      slopes, cos_b, sin_b, t, res)
        out["rgb"] = jnp.where(returned[:, None], rgb, 0.0).astype(jnp.uint8)
    return out


def _colour(palette, lighting, material, point, is_front, on_plane, ceiling_hit, slopes, cos_b, sin_b, t, res):
    """Textured, shaded colour (J, 3) of hits: vertical faces get (along-face, height) texture
    coordinates and a normal facing the ray; horizontal surfaces (x, y) and a vertical normal."""
    px, py, pz = point
    x_face = jnp.abs(px / res - jnp.round(px / res)) < jnp.abs(py / res - jnp.round(py / res))
    up = jnp.where(on_plane, jnp.where(ceiling_hit, -1.0, 1.0), jnp.where(slopes < 0, 1.0, -1.0))
    normal = (jnp.where(is_front & x_face, -jnp.sign(cos_b), 0.0), jnp.where(is_front & ~x_face, -jnp.sign(sin_b), 0.0),
              jnp.where(is_front, 0.0, up))
    tex_p = jnp.where(is_front, jnp.where(x_face, py, px), px)
    tex_q = jnp.where(is_front, pz, py)
    norm = jnp.sqrt(1.0 + slopes ** 2)
    ray = (cos_b / norm, sin_b / norm, slopes / norm)
    return shade(texture(palette, material, tex_p, tex_q, pz), normal, ray, t * norm, lighting)


@functools.lru_cache(maxsize=None)
def render_fn(camera: Camera, resolution: float, max_segments: int = 16, per_ray: bool = False,
              with_rgb: bool = True):
    """jit(vmap over poses) of the renderer: fn(arrays, poses (N, 3), lighting, palette) -> dict
    of jax arrays as `render` returns (without "rgb" if not with_rgb: depth and semantics only).
    per_ray=False requires camera.pitch == 0."""
    if not per_ray and camera.pitch != 0.0:
        raise ValueError("column rendering needs pitch == 0; use per_ray=True")
    bearing, slope, z_per_t = (np.asarray(a, np.float32) for a in _rays(camera))
    reach = float(camera.max_depth / z_per_t.min())  # horizontal metres the farthest ray may need
    h, w = camera.height, camera.width
    if per_ray:  # every pixel its own plane
        planes = (bearing.reshape(-1), slope.reshape(-1, 1), z_per_t.reshape(-1, 1))
    else:  # a column is a plane: (w,) bearings, (w, h) slopes
        planes = (bearing[0], slope.T, z_per_t.T)

    def one_pose(arrays, pose, lighting, palette):
        cast = functools.partial(_cast_plane, arrays, pose, camera=camera, res=resolution, reach=reach,
                                 max_segments=max_segments, palette=palette, lighting=lighting, with_rgb=with_rgb)
        out = jax.vmap(cast)(*(jnp.asarray(p) for p in planes))
        image = {}
        for name in ("rgb", "depth", "semantic")[0 if with_rgb else 1:]:
            value = out[name]
            if per_ray:
                value = value.reshape((h, w) + value.shape[2:])
            else:
                value = jnp.swapaxes(value, 0, 1)
            image[name] = value
        image["overflow"] = jnp.any(out["overflow"])
        return image

    return jax.jit(jax.vmap(one_pose, in_axes=(None, 0, None, None)))


def render(scene, poses, camera: Camera = Camera(), *, lighting: float = 1.0, palette: dict = PALETTE,
           max_segments: int = 16, per_ray: bool = None, with_rgb: bool = True) -> dict:
    """Render `scene` from body poses (N, 3) or (3,); see the module docstring."""
    poses = np.asarray(poses, np.float32)
    single = poses.ndim == 1
    per_ray = camera.pitch != 0.0 if per_ray is None else per_ray
    fn = render_fn(camera, float(scene.resolution), max_segments, per_ray, with_rgb)
    jpalette = {k: jnp.asarray(v) for k, v in palette.items()}
    out = fn(render_arrays(scene), jnp.asarray(poses.reshape(-1, 3)), jnp.float32(lighting), jpalette)
    out = {k: np.asarray(v) for k, v in out.items()}
    return {k: v[0] for k, v in out.items()} if single else out
