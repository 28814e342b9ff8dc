"""The canvas of a house being built, and how objects are placed on it against a wall.

Cells are RES metres (0.05); rectangles are (r0, c0, r1, c1) cells, half-open, in the scene grid
(rows along world y, columns along world x, as `rsmp_jax.sim.scene.Scene`). An object is a list of
box parts (part, label, bottom, top, material) in a local frame whose back is against a wall:
u along the wall, v into the room, in cells, so one description serves all four walls
(`to_rect` maps it onto side N, S, W or E of a room box). Heights are metres above the floor.
"""

import numpy as np

from rsmp_jax.classes import ID
from rsmp_jax.sim.materials import MATERIAL as M

RES = 0.05          # metres per cell
CEILING = 2.6       # metres
WALL = 2            # wall thickness, cells
MARGIN = 4          # void cells around the building
LINTEL = 2.05       # top of doorways, metres
MIN_ROOM = 2.2      # metres


def cells(metres: float) -> int:
    return max(1, int(round(metres / RES)))


class Canvas:
    """Mutable arrays while one house is being built (local to `build_house`)."""

    def __init__(self, shape):
        self.labels = np.zeros(shape, np.uint8)
        self.heights = np.zeros(shape, np.float32)
        self.bottoms = np.zeros(shape, np.float32)
        self.material = np.full(shape, M["void"], np.int32)
        self.floor = np.full(shape, M["void"], np.int32)
        self.taken = np.ones(shape, bool)       # True where nothing more may be placed
        self.keepout = np.zeros(shape, bool)    # walkways in front of doors and furniture

    def paint(self, rect, label, bottom, top, material):
        r0, c0, r1, c1 = rect
        self.labels[r0:r1, c0:c1] = ID[label] if isinstance(label, str) else label
        self.bottoms[r0:r1, c0:c1] = bottom
        self.heights[r0:r1, c0:c1] = top
        self.material[r0:r1, c0:c1] = material
        self.taken[r0:r1, c0:c1] = True

    def free(self, rect, keepout=True):
        r0, c0, r1, c1 = rect
        if r0 < 0 or c0 < 0 or r1 > self.taken.shape[0] or c1 > self.taken.shape[1] or r1 <= r0 or c1 <= c0:
            return False
        blocked = self.taken[r0:r1, c0:c1].any()
        return not (blocked or (keepout and self.keepout[r0:r1, c0:c1].any()))


def to_rect(room_box, side, offset, part):
    """A part (u0, v0, u1, v1) in cells of the frame with its back on `side` of the room box,
    shifted `offset` cells along the wall -> (r0, c0, r1, c1)."""
    r0, c0, r1, c1 = room_box
    u0, v0, u1, v1 = part
    if side == "N":
        return r0 + v0, c0 + offset + u0, r0 + v1, c0 + offset + u1
    if side == "S":
        return r1 - v1, c0 + offset + u0, r1 - v0, c0 + offset + u1
    if side == "W":
        return r0 + offset + u0, c0 + v0, r0 + offset + u1, c0 + v1
    return r0 + offset + u0, c1 - v1, r0 + offset + u1, c1 - v0  # "E"


def wall_length(room_box, side):
    r0, c0, r1, c1 = room_box
    return c1 - c0 if side in "NS" else r1 - r0


def room_depth(room_box, side):
    r0, c0, r1, c1 = room_box
    return r1 - r0 if side in "NS" else c1 - c0


OPPOSITE = {"N": "S", "S": "N", "W": "E", "E": "W"}
SIDES = ("N", "S", "W", "E")


def place(canvas, box, side, offset, parts, clear=0):
    """Paint an object (list of (part, label, bottom, top, material)) if all its cells are free;
    `clear` cells in front of it (v beyond its depth) must be free too and become keep-out."""
    rects = [to_rect(box, side, offset, p[0]) for p in parts]
    if not all(canvas.free(r) for r in rects):
        return None
    u0 = min(p[0][0] for p in parts)
    u1 = max(p[0][2] for p in parts)
    v1 = max(p[0][3] for p in parts)
    front = to_rect(box, side, offset, (u0, v1, u1, v1 + clear)) if clear else None
    if front is not None:
        if not canvas.free(front, keepout=False) or not inside(front, box):
            return None
    if not all(inside(r, box) for r in rects):
        return None
    for rect, (_, label, bottom, top, material) in zip(rects, parts):
        canvas.paint(rect, label, bottom, top, material)
    if front is not None:
        r0, c0, r1, c1 = front
        canvas.keepout[r0:r1, c0:c1] = True
    return rects


def inside(rect, box):
    return rect[0] >= box[0] and rect[1] >= box[1] and rect[2] <= box[2] and rect[3] <= box[3]


def try_wall(canvas, rng, box, parts, sides=SIDES, clear=0, tries=30, offset=None):
    """Place `parts` against a random wall of `sides` at a random offset; returns (side, offset, rects)."""
    length = max(p[0][2] for p in parts)
    for _ in range(tries):
        side = sides[rng.integers(len(sides))]
        span = wall_length(box, side) - length
        if span < 0:
            continue
        off = int(rng.integers(span + 1)) if offset is None else offset
        rects = place(canvas, box, side, off, parts, clear)
        if rects:
            return side, off, rects
    return None
