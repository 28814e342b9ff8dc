"""Experiment configs: `FILE.py:ARG` -> plain nested dict, checked against the known keys.

A config file in experiments/ defines `get_config(arg)` returning plain data, loaded by
`rsmp_jax.configs`. A training config reads:

    {"name": "cpu.py:m5",                       # what made it, for tables and run-dir checks
     "protocol": "cpu", "variant": "m5",
     "model": {"name": "m5", "width": ..., ...},  # checked by rsmp_jax.models.build_model
     "data":  {"root": "data/maps/cpu", "map_shape": [64, 64, 27],
               "train_split": "train", "eval_split": "test"},
     "train": {"batch_size": 8, "epochs": 4, "learning_rate": 2e-4, "seed": 0,
               "checkpoint_every": 100, "log_every": 10, "eval_batch_size": 32}}

The train section may also hold the optional keys of OPTIONAL ("beta1", "lr_decay_per_epoch",
"weight_decay", "poly_power"; rsmp_jax.train.optim: absent means Adam's b1 = 0.9, no weight decay
and a constant rate, as before they existed, so a config without them, and its run directory, is
unchanged). Unknown sections or keys (outside
"model", whose keys the model registry checks) raise UserError, and so do values out of range:
optional ones, and those of `LIMITS` (learning rate finite and > 0, counts >= 1, seed >= 0,
map_shape three positive ints).
"""

import json
import math

from rsmp_jax import configs
from rsmp_jax.errors import UserError

SCHEMA = {
    "name": str, "protocol": str, "variant": str,
    "model": dict,
    "data": {"root": str, "map_shape": list, "train_split": str, "eval_split": str},
    "train": {"batch_size": int, "epochs": int, "learning_rate": float, "seed": int,
              "checkpoint_every": int, "log_every": int, "eval_batch_size": int},
}
# section -> key -> (predicate on the value, what a valid value is); absent keys take optim.TRAIN_DEFAULTS
OPTIONAL = {
    "train": {"beta1": (lambda v: 0 <= v < 1, "a number in [0, 1)"),
              "lr_decay_per_epoch": (lambda v: 0 < v <= 1, "a number in (0, 1]"),
              "weight_decay": (lambda v: 0 <= v < 1, "a number in [0, 1)"),
              "poly_power": (lambda v: 0 <= v <= 10, "a number in [0, 10] (0: no poly decay)")},
}

LIMITS = {  # key -> (test, what it must be)
    "train.learning_rate": (lambda v: math.isfinite(v) and v > 0, "a finite number > 0"),
    "train.seed": (lambda v: v >= 0, "an int >= 0"),
    **{f"train.{key}": (lambda v: v >= 1, "an int >= 1")
       for key in ("batch_size", "epochs", "checkpoint_every", "log_every", "eval_batch_size")},
    "data.map_shape": (lambda v: len(v) == 3 and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1
                                                     for n in v), "[height, width, classes] of ints >= 1"),
}


def load_config(spec: str) -> dict:
    """'experiments/cpu.py:m5' (or a file with no ':ARG', meaning get_config(None)) -> checked config dict."""
    config = configs.load_config(spec)
    check_config(config, spec)
    return config


def check_config(config: dict, where: str) -> None:
    """Raise UserError naming the first unknown, missing or mistyped key."""
    if not isinstance(config, dict):
        raise UserError(f"{where}: get_config must return a dict, got {type(config).__name__}")
    _check_section(config, SCHEMA, where, "")
    for key, (ok, expected) in LIMITS.items():
        section, name = key.split(".")
        value = config[section][name]
        if not ok(value):
            raise UserError(f"{where}: config key '{key}' must be {expected}, got {value!r}")


def _check_section(section: dict, schema: dict, where: str, prefix: str) -> None:
    optional = OPTIONAL.get(prefix[:-1], {})
    for key in section:
        if key not in schema and key not in optional:
            raise UserError(f"{where}: unknown config key '{prefix}{key}' (known: {', '.join([*schema, *optional])})")
    for key, (valid, what) in optional.items():
        value = section.get(key)
        if key in section and (isinstance(value, bool) or not isinstance(value, (int, float)) or not valid(value)):
            raise UserError(f"{where}: config key '{prefix}{key}' must be {what}, got {value!r}")
    for key, kind in schema.items():
        if key not in section:
            raise UserError(f"{where}: config misses key '{prefix}{key}'")
        value = section[key]
        if isinstance(kind, dict):
            if not isinstance(value, dict):
                raise UserError(f"{where}: config key '{prefix}{key}' must be a dict")
            _check_section(value, kind, where, f"{prefix}{key}.")
        elif not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            if not (kind is float and isinstance(value, int) and not isinstance(value, bool)):
                raise UserError(f"{where}: config key '{prefix}{key}' must be {kind.__name__}, got {value!r}")


def canonical(config: dict) -> str:
    """The config as sorted JSON: equal strings <=> equal configs."""
    return json.dumps(config, sort_keys=True)
