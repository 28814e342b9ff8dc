"""A run directory: everything one training run writes, and nothing else.

    DIR/config.json          the config (written once; a different config is refused once anything
                             was made under it: a checkpoint or metrics; until then, as after a failed
                             start, the new config replaces it)
    DIR/log.jsonl            one JSON object per logged step: {"step", "epoch", "loss", ..., "maps_per_s"}
    DIR/checkpoint.npz       the latest train state (rsmp_jax.train.checkpoint), meta {"step", "total_steps", ...}
    DIR/metrics-SPLIT.json   `rsmp eval` output: scores on all and on unobserved cells
    DIR/metrics-SPLIT.md     the same as a per-class Markdown table

Every file is written atomically (rsmp_jax.files). Whoever writes DIR (train, eval) holds its
lock (`locked`, rsmp_jax.locks: DIR/.lock), so a second process on the same DIR exits 2 naming
the first; taking the lock also deletes temporaries left by killed writers
(rsmp_jax.files.remove_stale_temporaries).
"""

import contextlib
import json
from pathlib import Path

from rsmp_jax import locks
from rsmp_jax.configs import first_difference
from rsmp_jax.errors import UserError
from rsmp_jax.files import remove_stale_temporaries, write_text
from rsmp_jax.train.config import canonical

CONFIG, LOG, CHECKPOINT = "config.json", "log.jsonl", "checkpoint.npz"


@contextlib.contextmanager
def locked(run_dir, create: bool = False):
    """Hold DIR's lock for the `with` block; create=False: DIR must be a run directory already."""
    run_dir = Path(run_dir)
    if create:
        run_dir.mkdir(parents=True, exist_ok=True)
    else:
        read_config(run_dir)
    with locks.hold(run_dir, "run directory"):
        remove_stale_temporaries(run_dir)
        yield run_dir


def claim(run_dir, config: dict) -> Path:
    """Create DIR with config.json, or check that DIR was made by this very config (and is no dataset
    folder); a config.json under which nothing was made yet (made_under_config) is replaced."""
    run_dir = Path(run_dir)
    found = [name for name in ("manifest.json", "build.json") if (run_dir / name).is_file()]
    if found:
        raise UserError(f"--run-dir {run_dir}: is a dataset folder (it holds {found[0]}); choose another --run-dir")
    existing = read_config(run_dir, required=False)
    same = existing is not None and canonical(existing) == canonical(config)
    if existing is not None and not same and made_under_config(run_dir):
        raise UserError(f"{run_dir}: run directory of a different config ({existing.get('name')}; "
                        f"{first_difference(existing, config)}; it holds {', '.join(made_under_config(run_dir))}); "
                        "choose another --run-dir")
    if not same:  # new, or nothing made under the old config yet (a failed start): this config's
        run_dir.mkdir(parents=True, exist_ok=True)
        write_text(run_dir / CONFIG, json.dumps(config, indent=2, sort_keys=True) + "\n")
    return run_dir


def made_under_config(run_dir) -> list:
    """The files of DIR that its config made and that a new config would disown: the checkpoint and
    metrics (a log without a checkpoint is of a run that restarts from step 0 anyway)."""
    run_dir = Path(run_dir)
    return sorted(p.name for p in [run_dir / CHECKPOINT, *run_dir.glob("metrics-*.json")] if p.is_file())


def read_config(run_dir, required: bool = True):
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        if required:
            raise UserError(f"{run_dir}: not a run directory (no {CONFIG}); make one with `rsmp train`")
        return None
    try:
        config = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(config, dict):
        raise UserError(f"{path}: not a config (a JSON object), got {type(config).__name__}")
    return config


def _read_log(path: Path) -> tuple:
    """-> (records, clean): clean is False when the last line is half-written (no newline, or not JSON)."""
    if not path.is_file():
        return [], True
    text = path.read_text()
    lines = [line for line in text.splitlines() if line.strip()]
    records = []
    for number, line in enumerate(lines, start=1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if number < len(lines):  # only the last line can be half-written by a killed run
                raise UserError(f"{path}:{number}: not a JSON record") from None
    return records, not text or (len(records) == len(lines) and text.endswith("\n"))


def read_log(run_dir) -> list:
    """The log's records; a half-written last line (a run killed while writing it) is left out."""
    return _read_log(Path(run_dir) / LOG)[0]


def final_mean(run_dir, key: str, last_steps: int = 300):
    """Mean of the logged `key` over a run's last `last_steps` steps (the records after its last
    logged step minus `last_steps`), or None when no record has the key."""
    records = [r for r in read_log(run_dir) if key in r]
    if not records:
        return None
    tail = [r[key] for r in records if r["step"] > records[-1]["step"] - last_steps]
    return float(sum(tail) / len(tail))


def truncate_log(run_dir, step: int) -> None:
    """Keep the log records up to `step` (a resumed run re-logs what came after its checkpoint) and
    drop a half-written last line, so that the resumed run appends after whole records only."""
    records, clean = _read_log(Path(run_dir) / LOG)
    kept = [r for r in records if r["step"] <= step]
    if len(kept) != len(records) or not clean:
        write_text(Path(run_dir) / LOG, "".join(json.dumps(r) + "\n" for r in kept))
