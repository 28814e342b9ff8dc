"""The 27 semantic classes (L2M's reduction of the 40 Matterport3D categories) and their colours.

Class ids are the indices into `NAMES`; maps are (..., H, W, NUM_CLASSES) probabilities or
(..., H, W) int labels. `COLORS` are RGB uint8, one row per class, used by every figure.
"""

import numpy as np

NAMES = (
    "void", "chair", "door", "table", "cushion", "sofa", "bed", "plant", "sink", "toilet",
    "tv_monitor", "shower", "bathtub", "counter", "appliances", "structure", "other",
    "free_space", "picture", "cabinet", "chest_of_drawers", "stool", "towel", "fireplace",
    "gym_equipment", "seating", "clothes",
)
NUM_CLASSES = len(NAMES)
ID = {name: i for i, name in enumerate(NAMES)}

VOID, FREE_SPACE, STRUCTURE, DOOR = ID["void"], ID["free_space"], ID["structure"], ID["door"]

COLORS = np.array([
    [255, 255, 255],  # void: white (unknown / outside the building)
    [230, 25, 75],    # chair
    [170, 110, 40],   # door
    [245, 130, 48],   # table
    [250, 190, 212],  # cushion
    [145, 30, 180],   # sofa
    [70, 240, 240],   # bed
    [60, 180, 75],    # plant
    [0, 130, 200],    # sink
    [128, 128, 0],    # toilet
    [0, 0, 128],      # tv_monitor
    [170, 255, 195],  # shower
    [0, 200, 160],    # bathtub
    [255, 225, 25],   # counter
    [128, 0, 0],      # appliances
    [64, 64, 64],     # structure: dark grey walls
    [160, 160, 160],  # other
    [225, 225, 215],  # free_space: pale floor
    [240, 50, 230],   # picture
    [210, 245, 60],   # cabinet
    [154, 99, 36],    # chest_of_drawers
    [255, 215, 180],  # stool
    [220, 190, 255],  # towel
    [200, 60, 20],    # fireplace
    [0, 90, 60],      # gym_equipment
    [110, 80, 200],   # seating
    [255, 120, 120],  # clothes
], dtype=np.uint8)

assert COLORS.shape == (NUM_CLASSES, 3)


def colorize(labels: np.ndarray) -> np.ndarray:
    """(..., H, W) int labels in [0, 27) -> (..., H, W, 3) uint8 RGB."""
    labels = np.asarray(labels)
    if labels.size and (labels.min() < 0 or labels.max() >= NUM_CLASSES):
        raise ValueError(f"labels outside 0..{NUM_CLASSES - 1}: min {labels.min()}, max {labels.max()}")
    return COLORS[labels]
