"""Scenes: a 2.5D top-down description of a building, and the seeds that generate them.

A `Scene` is a frozen dataclass of numpy arrays over a grid of (Hs, Ws) cells of `resolution`
metres (world frame of `rsmp_jax.frames`: `labels[r, c]` covers x in [c res, (c+1) res),
y in [r res, (r+1) res)). Each cell holds at most one solid: the vertical interval
[bottoms, heights] metres above the floor, of class `labels` and appearance `material`
(an id into `rsmp_jax.sim.materials`). A cell with heights == 0 is bare floor; a wall spans
[0, ceiling_height]; an overhang (table top, door lintel, picture, towel) has bottoms > 0 and
the floor shows beneath it. The floor of a cell looks like `floor_material`.

| field | shape, dtype | meaning |
|---|---|---|
| labels | (Hs, Ws) uint8 | class id (rsmp_jax.classes) of what stands in the cell; free_space on bare floor, void outside |
| heights | (Hs, Ws) float32 | top of the solid, metres (0 = nothing stands there) |
| bottoms | (Hs, Ws) float32 | bottom of the solid, metres (default 0) |
| material | (Hs, Ws) int32 | appearance of the solid |
| floor_material | (Hs, Ws) int32 | appearance of the floor (default: the floor material of `materials`) |
| resolution | float | metres per cell (at most 0.1) |
| ceiling_height | float | metres; rays above it hit the ceiling (labelled free_space) |
| rooms | tuple of Room | room type and cell box, for statistics and sampling |
| seed | int | the scene seed (-1 for hand-built scenes) |

The arrays are private read-only copies, so derived data may be cached per scene.
`rsmp_jax.sim.generate.generate_scene(seed)` builds one procedurally; `scene_seeds(split, count)`
gives disjoint seeds per split.
"""

from dataclasses import dataclass

import numpy as np

from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.errors import UserError

SPLITS = ("train", "val", "test")
_SPLIT_BASE = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000}
_SPLIT_SIZE = 1_000_000


@dataclass(frozen=True)
class Room:
    """A rectangular room: `kind` (kitchen, living, ...) and its floor box (r0, c0, r1, c1), cells,
    half-open, walls excluded."""
    kind: str
    box: tuple


@dataclass(frozen=True, eq=False)
class Scene:
    labels: np.ndarray
    heights: np.ndarray
    material: np.ndarray
    resolution: float = 0.05
    bottoms: np.ndarray = None
    floor_material: np.ndarray = None
    ceiling_height: float = 2.6
    rooms: tuple = ()
    seed: int = -1

    def __post_init__(self):
        from rsmp_jax.sim.materials import MATERIAL

        labels = np.asarray(self.labels)
        shape = labels.shape
        if labels.ndim != 2 or labels.size == 0:
            raise ValueError(f"Scene.labels must be a non-empty (Hs, Ws) array, got shape {shape}")
        if labels.min() < 0 or labels.max() >= NUM_CLASSES:
            raise ValueError(f"Scene.labels outside 0..{NUM_CLASSES - 1}")
        if not 0 < self.resolution <= 0.1:
            raise ValueError(f"Scene.resolution must be in (0, 0.1] m, got {self.resolution}")
        bottoms = np.zeros(shape, np.float32) if self.bottoms is None else self.bottoms
        floor = np.full(shape, MATERIAL["floor"], np.int32) if self.floor_material is None else self.floor_material
        fields = {"labels": (labels, np.uint8), "heights": (self.heights, np.float32),
                  "bottoms": (bottoms, np.float32), "material": (self.material, np.int32),
                  "floor_material": (floor, np.int32)}
        for name, (value, dtype) in fields.items():
            value = np.asarray(value)
            if value.shape != shape:
                raise ValueError(f"Scene.{name} has shape {value.shape}, labels have {shape}")
            value = np.array(value, dtype=dtype, order="C")  # a private, read-only copy
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if np.any(self.bottoms > self.heights) or np.any(self.heights > self.ceiling_height + 1e-6):
            raise ValueError("Scene needs 0 <= bottoms <= heights <= ceiling_height in every cell")
        object.__setattr__(self, "rooms", tuple(self.rooms))

    @property
    def shape(self) -> tuple:
        return self.labels.shape

    @property
    def size_m(self) -> tuple:
        """(x extent, y extent) in metres."""
        return self.shape[1] * self.resolution, self.shape[0] * self.resolution


def scene_seeds(split: str, count: int) -> list:
    """The first `count` scene seeds of `split`; the splits' seed ranges are disjoint."""
    if split not in _SPLIT_BASE:
        raise UserError(f"--split: unknown split {split!r} (expected one of {', '.join(SPLITS)})")
    if not 0 <= count <= _SPLIT_SIZE:
        raise UserError(f"scene count must be in 0..{_SPLIT_SIZE}, got {count}")
    return [_SPLIT_BASE[split] + i for i in range(count)]


def split_of_seed(seed: int) -> str:
    """Which split a scene seed belongs to (the inverse of `scene_seeds`)."""
    for split, base in _SPLIT_BASE.items():
        if base <= seed < base + _SPLIT_SIZE:
            return split
    raise ValueError(f"seed {seed} belongs to no split")
