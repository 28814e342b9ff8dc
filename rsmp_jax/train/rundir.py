"""A run directory: everything one training run writes, and nothing else.

    DIR/config.json          the config (written once; a different config is refused)
    DIR/log.jsonl            one JSON object per logged step: {"step", "epoch", "loss", ..., "maps_per_s"}
    DIR/checkpoint.npz       the latest train state (rsmp_jax.train.checkpoint), meta {"step", "total_steps", ...}
    DIR/metrics-SPLIT.json   `rsmp eval` output: scores on all and on unobserved cells
    DIR/metrics-SPLIT.md     the same as a per-class Markdown table

Every file is written atomically (rsmp_jax.files).
"""

import json
from pathlib import Path

from rsmp_jax.errors import UserError
from rsmp_jax.files import write_text
from rsmp_jax.train.config import canonical

CONFIG, LOG, CHECKPOINT = "config.json", "log.jsonl", "checkpoint.npz"


def _first_difference(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key, "<missing>") != b.get(key, "<missing>"):
                return _first_difference(a.get(key, "<missing>"), b.get(key, "<missing>"), f"{prefix}{key}.")
    return f"{prefix[:-1]}: {a!r} here, {b!r} in the new config"


def claim(run_dir, config: dict) -> Path:
    """Create DIR with config.json, or check that DIR was made by this very config."""
    run_dir = Path(run_dir)
    existing = read_config(run_dir, required=False)
    if existing is None:
        run_dir.mkdir(parents=True, exist_ok=True)
        write_text(run_dir / CONFIG, json.dumps(config, indent=2, sort_keys=True) + "\n")
    elif canonical(existing) != canonical(config):
        raise UserError(f"{run_dir}: run directory of a different config ({existing.get('name')}; "
                        f"{_first_difference(existing, config)}); choose another --run-dir")
    return run_dir


def read_config(run_dir, required: bool = True):
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        if required:
            raise UserError(f"{run_dir}: not a run directory (no {CONFIG}); make one with `rsmp train`")
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise UserError(f"{path}: not valid JSON ({err.msg}, line {err.lineno})") from None


def read_log(run_dir) -> list:
    path = Path(run_dir) / LOG
    if not path.is_file():
        return []
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    records = []
    for number, line in enumerate(lines, start=1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if number < len(lines):  # only the last line can be half-written by a killed run
                raise UserError(f"{path}:{number}: not a JSON record") from None
    return records


def truncate_log(run_dir, step: int) -> None:
    """Keep the log records up to `step` (a resumed run re-logs what came after its checkpoint)."""
    records = read_log(run_dir)
    kept = [r for r in records if r["step"] <= step]
    if len(kept) != len(records):
        write_text(Path(run_dir) / LOG, "".join(json.dumps(r) + "\n" for r in kept))
