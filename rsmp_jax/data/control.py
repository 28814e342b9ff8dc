"""The relational control benchmark's maps (issue 31): what lies in the unobserved cells is decided
exactly by a class observed far away. docs/control.md says why; this module says how.

    rule = control_rule(protocol)              # {"key_classes", "hidden_classes", "table", "min_distance",
                                               #  "placement"}: class ids, the manifest's "rule"
    sample = control_map(protocol, seed)       # {"map" (S, S, 27) float32, "labels" (S, S) uint8,
                                               #  "observed" (S, S) bool} of one map
    plan = control_plan(protocol)              # {split: [task per shard]}, a task {"first_seed", "first_id", "count"}
    arrays = control_shard(protocol, task)     # the shard's arrays, keys of rsmp_jax.data.shards.DTYPES

One map (S = MapConfig.map_size cells a side, S even): a building of outer walls (structure) with void
outside, split through the map centre by a two-cell wall with a door into two rooms of free space. The
key room is partly observed (2-4 round views, the first around the key); the hidden room not at all.
The key room holds one key object, a class k of the protocol's table, and 2-5 distractor objects
(wholly observed); the hidden room holds one object of class table[k], nothing else: at the centre of
the room (placement "centre", the main rule; a hidden_size square) or at the key's point mirror across
the map centre, with the key's shape ("mirror"). Key and hidden classes occur nowhere else, so the
hidden object's cells are exactly the cells whose true class is a hidden class (the "rule cells") and
every key cell is observed. Key positions are drawn among those whose nearest cell lies more than
`min_distance` cells (Euclidean) from the nearest hidden cell. The key's class is drawn uniformly and
independently of everything else (sizes, layout, views, distractors), so without the key the hidden
class is uniform over the table's hidden classes. The whole map is then turned by 0-3 quarter turns.

Observed cells carry an accumulated distribution like the simulator's maps: 1-3 frames, each the
one-hot label of the cell (with probability `blur`, of a random 8-neighbour instead: registration
blur) plus MapConfig.epsilon, multiplied and normalised; unobserved cells are exactly uniform.
Map `seed` of a split is drawn from np.random.default_rng([protocol["seed"], seed]); the splits use
disjoint seeds (SPLIT_SEEDS), so everything is deterministic in the protocol. Loading and checking
control protocols, and checking the rule in a map: rsmp_jax.data.control_protocols (kept apart so that
this module, whose code the build fingerprints, holds only what decides a map).
"""

import numpy as np

from rsmp_jax.classes import DOOR, FREE_SPACE, ID, NUM_CLASSES, STRUCTURE, VOID
from rsmp_jax.errors import UserError
from rsmp_jax.mapping import MapConfig

SPLIT_SEEDS = {"train": 0, "val": 1_000_000, "test": 2_000_000}  # map j of a split has seed SPLIT_SEEDS[split] + j
PLACEMENTS = ("centre", "mirror")
DOOR_WIDTH = 4


def control_rule(protocol: dict) -> dict:
    """The rule as class ids (written into the dataset's manifest as "rule")."""
    return {"key_classes": [ID[k] for k in protocol["table"]],
            "hidden_classes": [ID[h] for h in protocol["table"].values()],
            "table": [[ID[k], ID[h]] for k, h in protocol["table"].items()],
            "min_distance": protocol["min_distance"], "placement": protocol["placement"]}


def rect_distance(a: tuple, b: tuple):
    """Euclidean distance (cells) between the nearest cells of two rectangles (top, left, height, width);
    the fields may be arrays (broadcast)."""
    dy = np.maximum(0, np.maximum(b[0] - (a[0] + a[2] - 1), a[0] - (b[0] + b[2] - 1)))
    dx = np.maximum(0, np.maximum(b[1] - (a[1] + a[3] - 1), a[1] - (b[1] + b[3] - 1)))
    return np.hypot(dy, dx)


def _hidden_rect(size: int, margin: int, key: tuple, protocol: dict) -> tuple:
    """The hidden object's rectangle in the canonical frame (key room on top); key's fields may be arrays."""
    if protocol["placement"] == "mirror":
        top, left, h, w = key
        return size - top - h, size - left - w, h, w
    s = protocol["hidden_size"]
    first, last = size // 2 + 1, size - margin - 2  # the hidden room's interior rows
    return (first + last + 1 - s) // 2, (size - s) // 2, s, s


def key_positions(size: int, margin: int, side: int, h: int, w: int, protocol: dict) -> np.ndarray:
    """(n, 2) top-left corners of an h x w key inside the key room's interior (rows margin + 1 ..
    S/2 - 2, columns side + 1 .. S - side - 2) that lie more than min_distance from the hidden object."""
    tops, lefts = np.meshgrid(np.arange(margin + 1, size // 2 - 1 - h + 1), np.arange(side + 1, size - side - 1 - w + 1),
                              indexing="ij")
    key = (tops, lefts, h, w)
    far = rect_distance(key, _hidden_rect(size, margin, key, protocol)) > protocol["min_distance"]
    return np.stack([tops[far], lefts[far]], axis=-1)


def _paint(labels: np.ndarray, rect: tuple, value: int) -> None:
    top, left, h, w = rect
    labels[top:top + h, left:left + w] = value


def _disks(size: int, centres: list, radii: list) -> np.ndarray:
    rows, cols = np.mgrid[:size, :size]
    seen = np.zeros((size, size), bool)
    for (r, c), radius in zip(centres, radii):
        seen |= (rows - r) ** 2 + (cols - c) ** 2 <= radius ** 2
    return seen


def _layout(protocol: dict, rng, size: int) -> tuple:
    """-> (labels (S, S) int64, observed (S, S) bool) in the canonical frame (key room on top)."""
    half = size // 2
    keys, hidden = control_rule(protocol)["key_classes"], control_rule(protocol)["hidden_classes"]
    distractors = [ID[n] for n in protocol["distractors"]]
    margin = int(rng.integers(1, 5))  # the same on both sides of the centre: the two rooms mirror each other
    side = int(rng.integers(1, 5))
    labels = np.full((size, size), VOID, np.int64)
    labels[margin:size - margin, side:size - side] = STRUCTURE
    labels[margin + 1:size - margin - 1, side + 1:size - side - 1] = FREE_SPACE
    labels[half - 1:half + 1, side + 1:size - side - 1] = STRUCTURE
    door = int(rng.integers(side + 2, size - side - 2 - DOOR_WIDTH + 1))
    labels[half - 1:half + 1, door:door + DOOR_WIDTH] = DOOR

    h, w = (int(v) for v in rng.integers(3, 6, size=2))
    positions = key_positions(size, margin, side, h, w, protocol)
    if not positions.size:
        raise UserError(f"control protocol {protocol['name']}: no key position lies more than min_distance "
                        f"{protocol['min_distance']} from the hidden object (margin {margin})")
    top, left = positions[rng.integers(len(positions))]
    key = (int(top), int(left), h, w)
    choice = int(rng.integers(len(keys)))
    _paint(labels, key, keys[choice])
    _paint(labels, _hidden_rect(size, margin, key, protocol), hidden[choice])

    room = np.zeros((size, size), bool)  # what may be observed: the key room and its walls
    room[margin:half, side:size - side] = True
    interior = (margin + 1, half - 2, side + 1, size - side - 2)  # first/last row, first/last column
    centres = [(key[0] + h / 2 - 0.5 + rng.integers(-2, 3), key[1] + w / 2 - 0.5 + rng.integers(-2, 3))]
    radii = [int(rng.integers(7, 11))]
    for _ in range(int(rng.integers(1, 4))):
        centres.append((rng.integers(interior[0], interior[1] + 1), rng.integers(interior[2], interior[3] + 1)))
        radii.append(int(rng.integers(5, 11)))
    observed = _disks(size, centres, radii) & room

    taken = np.zeros((size, size), bool)  # objects keep a free cell between them
    taken[max(key[0] - 1, 0):key[0] + h + 1, max(key[1] - 1, 0):key[1] + w + 1] = True
    for _ in range(int(rng.integers(2, 6))):
        cls = distractors[int(rng.integers(len(distractors)))]
        dh, dw = (int(v) for v in rng.integers(2, 5, size=2))
        for _ in range(30):
            r = int(rng.integers(interior[0], interior[1] - dh + 2))
            c = int(rng.integers(interior[2], interior[3] - dw + 2))
            if not taken[r:r + dh, c:c + dw].any() and observed[r:r + dh, c:c + dw].all():
                _paint(labels, (r, c, dh, dw), cls)
                taken[max(r - 1, 0):r + dh + 1, max(c - 1, 0):c + dw + 1] = True
                break
    return labels, observed


def _accumulated(labels: np.ndarray, observed: np.ndarray, rng, blur: float, epsilon: float) -> np.ndarray:
    """(S, S, 27) float32: 1-3 noisy one-hot frames + epsilon per observed cell, multiplied and
    normalised; exactly uniform where unobserved. A frame's (one-hot + epsilon) puts (1 + eps) / eps
    times more on the class it saw than on the others, so the product of n frames is proportional to
    ((1 + eps) / eps) ** (times each class was seen)."""
    size = labels.shape[0]
    frames = rng.integers(1, 4, size=labels.shape)
    rows, cols = np.mgrid[:size, :size]
    seen_counts = np.zeros(labels.shape + (NUM_CLASSES,))
    for f in range(3):
        shifted = rng.random(labels.shape) < blur
        dr = np.where(shifted, rng.integers(-1, 2, labels.shape), 0)
        dc = np.where(shifted, rng.integers(-1, 2, labels.shape), 0)
        seen = labels[np.clip(rows + dr, 0, size - 1), np.clip(cols + dc, 0, size - 1)]
        seen_counts[rows, cols, seen] += f < frames
    log_p = seen_counts * np.log1p(1 / epsilon)
    probs = np.exp(log_p - log_p.max(-1, keepdims=True))
    probs /= probs.sum(-1, keepdims=True)
    return np.where(observed[..., None], probs, 1.0 / NUM_CLASSES).astype(np.float32)


def control_map(protocol: dict, seed: int) -> dict:
    """One map of the protocol: {"map" (S, S, 27) float32, "labels" (S, S) uint8, "observed" (S, S) bool}."""
    config = MapConfig(**protocol["mapping"])
    rng = np.random.default_rng([protocol["seed"], seed])
    labels, observed = _layout(protocol, rng, config.map_size)
    turns = int(rng.integers(4))
    labels, observed = np.rot90(labels, turns), np.rot90(observed, turns)
    probs = _accumulated(labels, observed, rng, protocol["blur"], config.epsilon)
    return {"map": probs, "labels": labels.astype(np.uint8), "observed": observed.copy()}


def control_plan(protocol: dict) -> dict:
    """{split: shard tasks}: shard s of a split holds maps [s P, (s + 1) P), P = maps_per_shard."""
    size = protocol["maps_per_shard"]
    return {split: [{"first_id": i, "first_seed": base + i, "count": min(size, protocol["maps"][split] - i)}
                    for i in range(0, protocol["maps"][split], size)]
            for split, base in SPLIT_SEEDS.items()}


def control_shard(protocol: dict, task: dict) -> dict:
    """The arrays of one shard task (keys of rsmp_jax.data.shards.DTYPES): "episode" is the map's index
    in its split, "step" 0, "scene_seed" the map's seed (control_map(protocol, seed) makes it again)."""
    seeds = [task["first_seed"] + i for i in range(task["count"])]
    maps = [control_map(protocol, seed) for seed in seeds]
    return {"map": np.stack([m["map"] for m in maps]), "labels": np.stack([m["labels"] for m in maps]),
            "observed": np.stack([m["observed"] for m in maps]),
            "episode": np.arange(task["first_id"], task["first_id"] + task["count"]),
            "step": np.zeros(task["count"]), "scene_seed": np.array(seeds)}
