"""Control protocols (rsmp_jax.data.control): loading and checking them, and checking the rule in a map.

    check_control_protocol(protocol, where)     # UserError naming the first bad key
    protocol = find_control_protocol(name)      # the checked protocol of experiments/datasets.py, or None
    name = folder_protocol("data/maps/control")  # the protocol (simulated or control) a data root names
    problems = rule_violations(probs, labels, observed, rule)   # [] where the rule holds in the map
"""

from pathlib import Path

import numpy as np

from rsmp_jax.classes import DOOR, FREE_SPACE, ID, STRUCTURE, VOID
from rsmp_jax.data.control import PLACEMENTS, SPLIT_SEEDS, key_positions
from rsmp_jax.errors import UserError
from rsmp_jax.mapping import MapConfig

BACKGROUND = (VOID, STRUCTURE, FREE_SPACE, DOOR)  # no key, hidden or distractor class may be one of these
KEYS = ("name", "generator", "maps", "maps_per_shard", "seed", "table", "distractors", "min_distance",
        "hidden_size", "placement", "blur", "mapping")


def _class_ids(names, where: str, key: str) -> list:
    unknown = [n for n in names if n not in ID]
    if unknown:
        raise UserError(f"{where}: '{key}' names unknown classes {unknown}")
    return [ID[n] for n in names]


def check_control_protocol(protocol, where: str) -> None:
    """UserError naming the first missing key or bad value of a control protocol."""
    if not isinstance(protocol, dict):
        raise UserError(f"{where}: a protocol must be a dict, got {type(protocol).__name__}")
    for key in KEYS:
        if key not in protocol:
            raise UserError(f"{where}: control protocol misses key '{key}'")
    maps = protocol["maps"]
    if not (isinstance(maps, dict) and set(maps) == set(SPLIT_SEEDS)
            and all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 1_000_000 for n in maps.values())):
        raise UserError(f"{where}: 'maps' must give an int in [0, 1e6) for each of train, val, test, got {maps!r}")
    for key, low in (("maps_per_shard", 1), ("seed", 0), ("hidden_size", 1)):
        if not (isinstance(protocol[key], int) and not isinstance(protocol[key], bool) and protocol[key] >= low):
            raise UserError(f"{where}: '{key}' must be an int >= {low}, got {protocol[key]!r}")
    table = protocol["table"]
    if not (isinstance(table, dict) and len(table) >= 2 and all(isinstance(v, str) for v in table.values())):
        raise UserError(f"{where}: 'table' must map >= 2 key class names to hidden class names, got {table!r}")
    keys, hidden = _class_ids(table, where, "table"), _class_ids(table.values(), where, "table")
    distractors = _class_ids(protocol["distractors"], where, "distractors")
    if len(set(hidden)) != len(hidden):
        raise UserError(f"{where}: 'table' maps two keys to one hidden class (the rule must be a one-to-one lookup)")
    used = keys + hidden + distractors
    if len(set(used)) != len(used) or set(used) & set(BACKGROUND) or not distractors:
        raise UserError(f"{where}: key, hidden and distractor classes must be distinct, non-empty and no background "
                        "class (void, structure, free_space, door)")
    if protocol["placement"] not in PLACEMENTS:
        raise UserError(f"{where}: 'placement' must be one of {', '.join(PLACEMENTS)}, got {protocol['placement']!r}")
    for key in ("min_distance", "blur"):
        value = protocol[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise UserError(f"{where}: '{key}' must be a number >= 0, got {value!r}")
    if protocol["blur"] > 1:
        raise UserError(f"{where}: 'blur' is a probability, got {protocol['blur']}")
    try:
        size = MapConfig(**protocol["mapping"]).map_size
    except (TypeError, ValueError) as err:
        raise UserError(f"{where}: 'mapping': {err}") from None
    if size % 2 or size < 32:
        raise UserError(f"{where}: control maps need an even map_size >= 32, got {size}")
    if not key_positions(size, 4, 4, 5, 5, protocol).size:  # the largest margins and key
        raise UserError(f"{where}: no key position lies more than min_distance {protocol['min_distance']} cells "
                        f"from the hidden object in a {size}-cell map")


def is_control(protocol: dict) -> bool:
    return protocol.get("generator") == "control"


def find_control_protocol(name: str, path=None):
    """The control protocol `name` of the protocol file `path` (default experiments/datasets.py),
    checked; None where `name` is a simulated protocol or none at all (rsmp_jax.data.plan reports those)."""
    from rsmp_jax.configs import experiments_file, load_config

    try:
        protocol = load_config(f"{path or experiments_file('datasets.py')}:{name}", where="--protocol")
    except UserError:
        return None
    if not (isinstance(protocol, dict) and is_control(protocol)):
        return None
    check_control_protocol(protocol, f"--protocol {name}")
    return protocol


def folder_protocol(root, path=None):
    """The dataset protocol, simulated or control, that a training config's data root names
    (data/maps/<protocol>), or None."""
    from rsmp_jax.data.plan import protocol_of_folder

    name = Path(root).name
    return protocol_of_folder(root, path) or (name if find_control_protocol(name, path) is not None else None)


def rule_violations(probs: np.ndarray, labels: np.ndarray, observed: np.ndarray, rule: dict) -> list:
    """What breaks the rule in one map (probs (S, S, 27), labels (S, S), observed (S, S)): a list of
    messages, [] if it holds. Brute force over the cells, apart from how control_map makes them: one
    key class and one hidden class present, hidden == table[key], every key cell observed and the
    input's argmax shows the key (its class wins the vote of the key classes over the observed
    cells), every hidden cell unobserved, nearest key and hidden cells more than min_distance apart,
    unobserved cells uniform."""
    keys = [k for k in rule["key_classes"] if (labels == k).any()]
    hidden = [h for h in rule["hidden_classes"] if (labels == h).any()]
    if len(keys) != 1 or len(hidden) != 1:
        return [f"{len(keys)} key classes and {len(hidden)} hidden classes in the ground truth, expected 1 and 1"]
    key, found = keys[0], hidden[0]
    decided = {k: h for k, h in rule["table"]}[key]
    problems = []
    if decided != found:
        problems.append(f"hidden class {found}, the table says {decided} for key {key}")
    if not observed[labels == key].all():
        problems.append("the key is not wholly observed")
    seen = probs.argmax(-1)[observed]
    votes = [(seen == k).sum() for k in rule["key_classes"]]
    if rule["key_classes"][int(np.argmax(votes))] != key:
        problems.append(f"the input's argmax shows key class {rule['key_classes'][int(np.argmax(votes))]}, not {key}")
    if observed[labels == found].any():
        problems.append("part of the hidden object is observed")
    key_cells, hidden_cells = np.argwhere(labels == key), np.argwhere(labels == found)
    nearest = np.sqrt(((key_cells[:, None, :] - hidden_cells[None, :, :]) ** 2).sum(-1)).min()
    if nearest <= rule["min_distance"]:
        problems.append(f"key and hidden object {nearest:.1f} cells apart, not more than {rule['min_distance']}")
    if not np.allclose(probs[~observed], 1 / probs.shape[-1], atol=1e-3):
        problems.append("unobserved cells are not uniform")
    return problems
