"""The 40 Matterport3D categories (mpcat40) -> our 27 classes (rsmp_jax.classes), as L2M reduces them.

For Habitat / MP3D users: convert semantic images labelled with mpcat40 ids (Matterport's
metadata/mpcat40.tsv: 0 void ... 40 misc, and 41 unlabeled) before mapping them:
    semantic27 = mpcat40.to_27(semantic40)
The table is L2M's `label_conversion_40_27` (Georgakis et al., "Learning to Map for Active
Semantic Goal Navigation"), which the RSMPNet paper follows (section 4.1); -1 and 41 (unlabeled)
map to void. Walls, windows and columns become structure; floor, stairs and ceiling free_space;
the categories without a class of their own (curtain, mirror, lighting, beam, railing, shelving,
blinds, board_panel, furniture, objects, misc) become other. docs/mapping.md prints the table.
"""

import numpy as np

from rsmp_jax.classes import ID

MPCAT40 = (
    "void", "wall", "floor", "chair", "door", "table", "picture", "cabinet", "cushion", "window", "sofa", "bed",
    "curtain", "chest_of_drawers", "plant", "sink", "stairs", "ceiling", "toilet", "stool", "towel", "mirror",
    "tv_monitor", "shower", "column", "bathtub", "counter", "fireplace", "lighting", "beam", "railing",
    "shelving", "blinds", "gym_equipment", "seating", "board_panel", "furniture", "appliances", "clothes",
    "objects", "misc", "unlabeled",
)

_RENAMED = {"wall": "structure", "window": "structure", "column": "structure", "floor": "free_space",
            "stairs": "free_space", "ceiling": "free_space", "unlabeled": "void"}

# mpcat40 id -> class id; names shared by both sets map to themselves, the rest to "other".
TABLE = np.array([ID.get(_RENAMED.get(name, name), ID["other"]) for name in MPCAT40], np.uint8)


def to_27(labels40) -> np.ndarray:
    """(...) int mpcat40 ids in -1..41 -> (...) uint8 class ids in 0..26 (-1 is void)."""
    labels40 = np.asarray(labels40).astype(np.int64)
    if labels40.size and (labels40.min() < -1 or labels40.max() >= len(MPCAT40)):
        raise ValueError(f"mpcat40 ids must be in -1..{len(MPCAT40) - 1}, got {labels40.min()}..{labels40.max()}")
    return TABLE[np.where(labels40 < 0, 0, labels40)]
