"""Experiment configs: `FILE.py:ARG` -> plain nested dict, checked against the known keys.

A config file in experiments/ defines `get_config(arg)` returning plain data (dicts, lists, str,
int, float, bool). The file is run with its own folder on `sys.path`, so configs can share a
module beside them (experiments/map_prediction.py). A training config reads:

    {"name": "cpu.py:m5",                       # what made it, for tables and run-dir checks
     "protocol": "cpu", "variant": "m5",
     "model": {"name": "m5", "width": ..., ...},  # checked by rsmp_jax.models.build_model
     "data":  {"root": "data/maps/cpu", "map_shape": [64, 64, 27],
               "train_split": "train", "eval_split": "test"},
     "train": {"batch_size": 8, "epochs": 4, "learning_rate": 2e-4, "seed": 0,
               "checkpoint_every": 100, "log_every": 10, "eval_batch_size": 32}}

Unknown sections or keys (outside "model", whose keys the model registry checks) raise UserError.
"""

import importlib.util
import json
import sys
from pathlib import Path

from rsmp_jax.errors import UserError

SCHEMA = {
    "name": str, "protocol": str, "variant": str,
    "model": dict,
    "data": {"root": str, "map_shape": list, "train_split": str, "eval_split": str},
    "train": {"batch_size": int, "epochs": int, "learning_rate": float, "seed": int,
              "checkpoint_every": int, "log_every": int, "eval_batch_size": int},
}


def load_module(path: str, function: str):
    """Run the Python file `path` (its folder on sys.path) -> its attribute `function`."""
    file = Path(path)
    if file.suffix != ".py" or not file.is_file():
        raise UserError(f"{path}: no such config file (expected experiments/NAME.py[:VARIANT])")
    module_spec = importlib.util.spec_from_file_location(f"rsmp_config_{file.stem}", file)
    module = importlib.util.module_from_spec(module_spec)
    sys.path.insert(0, str(file.parent.resolve()))
    try:
        module_spec.loader.exec_module(module)
    finally:
        sys.path.pop(0)
    if not hasattr(module, function):
        raise UserError(f"{path}: defines no {function}")
    return getattr(module, function)


def load_config(spec: str) -> dict:
    """'experiments/cpu.py:m5' (or a file with no ':ARG', meaning get_config(None)) -> config dict."""
    path, _, arg = spec.partition(":")
    get_config = load_module(path, "get_config")
    try:
        config = get_config(arg or None)
    except (KeyError, ValueError) as err:
        raise UserError(f"{spec}: {err.args[0] if err.args else err}") from None
    check_config(config, spec)
    return json.loads(json.dumps(config))  # plain data: tuples become lists, as in config.json


def check_config(config: dict, where: str) -> None:
    """Raise UserError naming the first unknown, missing or mistyped key."""
    if not isinstance(config, dict):
        raise UserError(f"{where}: get_config must return a dict, got {type(config).__name__}")
    _check_section(config, SCHEMA, where, "")


def _check_section(section: dict, schema: dict, where: str, prefix: str) -> None:
    for key in section:
        if key not in schema:
            raise UserError(f"{where}: unknown config key '{prefix}{key}' (known: {', '.join(schema)})")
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
