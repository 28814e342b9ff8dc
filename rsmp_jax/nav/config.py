"""The navigation config's keys (experiments/nav.py `get_config`), checked before any work.

`check_config(cfg, where)` raises UserError naming the first unknown or missing key, so a typo'd
key is never ignored and a map-prediction config given to `rsmp nav` is refused in one line.
Values are not range-checked here (the code that reads them does).
"""

from rsmp_jax.errors import UserError

# section -> (required keys, optional keys); None: a plain value
SECTIONS = {
    "name": None, "weights": None, "features": None, "seed": None,
    "building": ({"corridor_length", "corridor_width", "wall", "door_width", "aisle_width", "clearance",
                  "resolution", "rooms"}, {"furniture_seed", "appearance_seed", "lighting", "pictures"}),
    "camera": ({"width", "height", "hfov_deg", "height_m", "max_depth"}, set()),
    "robot": ({"radius", "dt", "noise_scale", "noise_yaw"}, set()),
    "control": ({"speed", "correct_forward", "strafe", "correct_rate", "turn_rate", "localise", "confirm",
                 "rrm_min_prob", "rrm_expected", "rrm_window", "arrive_confirm", "arrive_steps", "relocalise", "look_around",
                 "bump_retry", "retry_walk"}, set()),
    "runs": ({"table4_room", "approach", "offset", "yaw_deg", "room_start_depth", "seed"}, set()),
    "validation": ({"rooms", "seed", "seeds", "control", "heads"}, {"compare"}),
    "buildings": ({"seed", "test", "shapes", "rooms", "table4_seeds", "figure10_seeds", "max_steps", "control",
                   "validation_rooms", "validation_tours"}, {"validation_building"}),
    "collect": ({"prm_spacing", "circle_headings", "rr_poses", "none_poses", "srm_spacing", "srm_per_state",
                 "epochs", "seeds", "variants", "variant_loop", "max_steps", "batch", "variant"}, {"srm_grid", "srm_mirror"}),
    "heads": ({"lr", "epochs", "batch", "relu_logits", "weight_decay", "protocols"}, {"mirror", "train_fraction"}),
    "split": ({"train", "val", "seed", "block", "gap_m", "gap_deg", "sectors"}, set()),
    "jitter": ({"xy", "yaw_deg"}, set()),
    "start_jitter": ({"xy", "yaw_deg"}, set()),
}


def _check_keys(keys, required, optional, where: str, prefix: str) -> None:
    unknown = sorted(set(keys) - set(required) - set(optional))
    if unknown:
        raise UserError(f"{where}: unknown nav config key '{prefix}{unknown[0]}' (known: "
                        f"{', '.join(sorted(set(required) | set(optional)))})")
    missing = sorted(set(required) - set(keys))
    if missing:
        raise UserError(f"{where}: nav config misses key '{prefix}{missing[0]}'")


def check_config(cfg, where: str) -> None:
    if not isinstance(cfg, dict):
        raise UserError(f"{where}: get_config must return a dict, got {type(cfg).__name__}")
    if "model" in cfg and "building" not in cfg:
        raise UserError(f"{where}: a map-prediction config; `rsmp nav` takes a nav config (experiments/nav.py:NAME)")
    _check_keys(cfg, SECTIONS, {"cache_features", "network"}, where, "")
    for section, keys in SECTIONS.items():
        if keys is None:
            continue
        if not isinstance(cfg[section], dict):
            raise UserError(f"{where}: nav config key '{section}' must be a dict, got {cfg[section]!r}")
        _check_keys(cfg[section], *keys, where, f"{section}.")
