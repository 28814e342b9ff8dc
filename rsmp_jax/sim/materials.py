"""Materials: per-cell appearance ids -> procedural colour, and the shading the renderer applies.

A palette is a dict of numpy arrays with one row per material id:
  "color" (M, 3) float32 RGB in [0, 255], "color2" (M, 3) the texture's second colour,
  "pattern" (M,) int32 (one of PATTERNS), "scale" (M,) float32 metres (the texture's period).
`PALETTE` is the default; `MATERIAL[name]` its ids. Build your own with `make_palette(rows)`.

`texture(palette, material, p, q, z)` (jax, any shape): texture coordinates (p, q) in metres
(along a wall and height for vertical faces, world x and y for horizontal surfaces), z the hit
height -> (..., 3) float32 colour. `shade(color, normal, ray_dir, distance, lighting)` (vectors as
(x, y, z) tuples of arrays) applies an
ambient term, a Lambert term from a fixed sky light, a camera headlight and a distance falloff,
scaled by `lighting` (1 = normal, 0 = dark).
"""

import jax.numpy as jnp
import numpy as np

PATTERNS = ("plain", "planks", "tiles", "checker", "noise", "window", "stripes_z", "brick", "panels")
_P = {name: i for i, name in enumerate(PATTERNS)}

#            name            color              color2            pattern      scale
_ROWS = (
    ("wall",          (205, 200, 188), (192, 187, 176), "noise",     0.08),
    ("wall_blue",     (170, 190, 210), (160, 180, 200), "noise",     0.08),
    ("wall_green",    (185, 205, 170), (175, 195, 160), "noise",     0.08),
    ("wall_yellow",   (225, 210, 160), (212, 198, 150), "noise",     0.08),
    ("window",        (205, 200, 188), (120, 170, 215), "window",    1.00),
    ("floor",         (150, 108, 68),  (118, 82, 50),   "planks",    0.18),
    ("floor_tile",    (214, 214, 208), (140, 140, 140), "tiles",     0.30),
    ("floor_carpet",  (125, 120, 145), (100, 96, 120),  "noise",     0.04),
    ("floor_dark",    (95, 70, 50),    (75, 55, 40),    "planks",    0.15),
    ("floor_rubber",  (60, 62, 66),    (45, 47, 50),    "noise",     0.05),
    ("ceiling",       (242, 242, 236), (232, 232, 226), "plain",     1.00),
    ("door",          (140, 92, 52),   (112, 72, 40),   "panels",    0.40),
    ("door_frame",    (235, 232, 225), (210, 205, 198), "plain",     1.00),
    ("wood",          (165, 115, 65),  (140, 95, 52),   "planks",    0.10),
    ("wood_light",    (205, 170, 120), (185, 150, 105), "planks",    0.12),
    ("fabric_red",    (165, 55, 55),   (140, 45, 45),   "noise",     0.03),
    ("fabric_blue",   (60, 85, 150),   (50, 70, 125),   "noise",     0.03),
    ("fabric_grey",   (130, 130, 135), (110, 110, 115), "noise",     0.03),
    ("fabric_beige",  (215, 200, 170), (195, 180, 150), "noise",     0.03),
    ("white",         (238, 238, 238), (222, 222, 222), "plain",     1.00),
    ("metal",         (172, 176, 182), (150, 154, 160), "stripes_z", 0.05),
    ("stone",         (222, 216, 205), (185, 180, 172), "noise",     0.06),
    ("plant",         (55, 125, 50),   (30, 80, 30),    "noise",     0.04),
    ("screen",        (22, 22, 28),    (40, 40, 50),    "plain",     1.00),
    ("picture",       (185, 65, 60),   (60, 70, 170),   "checker",   0.15),
    ("towel",         (235, 205, 205), (205, 175, 175), "stripes_z", 0.06),
    ("glass",         (185, 215, 225), (165, 200, 215), "plain",     1.00),
    ("brick",         (150, 62, 42),   (105, 45, 30),   "brick",     0.25),
    ("rubber",        (42, 42, 48),    (190, 35, 35),   "stripes_z", 0.20),
    ("clothes",       (90, 110, 160),  (200, 200, 205), "noise",     0.05),
    ("other",         (150, 140, 122), (130, 120, 105), "plain",     1.00),
    ("void",          (0, 0, 0),       (0, 0, 0),       "plain",     1.00),
)

MATERIAL = {row[0]: i for i, row in enumerate(_ROWS)}


def make_palette(rows) -> dict:
    """rows: (name, color, color2, pattern name, scale) tuples -> palette dict (see module doc)."""
    return {"color": np.array([r[1] for r in rows], np.float32),
            "color2": np.array([r[2] for r in rows], np.float32),
            "pattern": np.array([_P[r[3]] for r in rows], np.int32),
            "scale": np.array([r[4] for r in rows], np.float32)}


PALETTE = make_palette(_ROWS)


def _hash(i, j, k):
    """Deterministic pseudo-random numbers in [0, 1) from integer-valued lattice coordinates
    (an integer mix: cheaper than the usual sin hash, and exact on every backend)."""
    h = (i.astype(jnp.int32) * 73856093) ^ (j.astype(jnp.int32) * 19349663) ^ (jnp.asarray(k).astype(jnp.int32) * 83492791)
    h = h.astype(jnp.uint32)
    h = (h ^ (h >> 13)) * jnp.uint32(0x5BD1E995)
    h = h ^ (h >> 15)
    return (h & jnp.uint32(0xFFFFFF)).astype(jnp.float32) / float(1 << 24)


def texture(palette: dict, material, p, q, z):
    color, color2 = palette["color"][material], palette["color2"][material]
    pattern, scale = palette["pattern"][material], palette["scale"][material]
    fp, fq, fz = p / scale, q / scale, z / scale
    ip, iq = jnp.floor(fp), jnp.floor(fq)
    grain = _hash(jnp.floor(p / 0.02), jnp.floor(q / 0.02), material)
    brick_row = jnp.floor(z / (scale * 0.4))
    patterns = (
        0.15 * grain,                                                            # plain
        0.6 * _hash(iq, jnp.floor(fp / 6.0 + 0.37 * iq), 1.0) + 0.15 * grain,    # planks along p
        ((fp - ip < 0.05) | (fq - iq < 0.05)).astype(jnp.float32),               # tiles with grout
        jnp.mod(ip + iq, 2.0),                                                    # checker
        _hash(ip, iq, jnp.floor(fz)),                                            # noise
        ((z > 0.9) & (z < 2.1)).astype(jnp.float32),                              # window pane
        jnp.mod(jnp.floor(fz), 2.0),                                             # horizontal stripes
        ((jnp.mod(z, scale * 0.4) < 0.02)
         | (jnp.mod(p / scale + 0.5 * brick_row, 1.0) < 0.06)).astype(jnp.float32),  # brick courses
        ((jnp.mod(fp, 1.0) < 0.1) | (jnp.mod(z / 0.5, 1.0) < 0.08)).astype(jnp.float32),  # door panels
    )
    # A chain of selects (fused into one loop by XLA) rather than a stack and a gather.
    t = jnp.zeros_like(p)
    for i, value in enumerate(patterns):
        t = jnp.where(pattern == i, value, t)
    t = t[..., None]
    return color + (color2 - color) * t


# Sky light from above and to the side; the headlight makes facing surfaces brighter.
_SKY = np.array([0.3, 0.45, 0.84], np.float32) / np.linalg.norm([0.3, 0.45, 0.84])


def shade(color, normal, ray_dir, distance, lighting):
    """color (..., 3); normal, ray_dir: (x, y, z) tuples of (...) arrays, unit vectors in the world;
    distance (...) metres."""
    nx, ny, nz = normal
    rx, ry, rz = ray_dir
    sky = jnp.maximum(nx * _SKY[0] + ny * _SKY[1] + nz * _SKY[2], 0.0)
    head = jnp.abs(nx * rx + ny * ry + nz * rz)
    gain = lighting * (0.35 + 0.3 * sky + 0.45 * head) / (1.0 + 0.015 * distance ** 2)
    return jnp.clip(color * gain[..., None], 0.0, 255.0)
