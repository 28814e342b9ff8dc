"""`rsmp ablation --status`: where each run of a campaign stands, without training anything.

    rows = campaign_status("cpu_wide", "runs", records="experiments/results/runs", seeds=(0, 1, 2))
    print(status_table(rows))

A run (runs_root/<protocol>-<variant>-s<seed>, the names of `rsmp ablation`) is "running" while a
process holds its lock, "stopped" when it has logged fewer steps than the run has but nobody trains
it (`rsmp ablation` resumes it from its checkpoint), else "done" when it or its record holds test
metrics of its last step, and "not started" otherwise (a record's run trained again reads running or
stopped, the record's test mIoU beside it). The time left is the remaining steps at the speed of its last RECENT log
records (maps/s), so it is what the run would need alone at the current load, evaluation excluded.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rsmp_jax import locks
from rsmp_jax.campaign.ablation import plan_runs
from rsmp_jax.data.dataset import open_split
from rsmp_jax.errors import UserError
from rsmp_jax.eval.tables import SPLIT
from rsmp_jax.train.loop import build_model
from rsmp_jax.train.rundir import LOG, read_log

RECENT = 20  # log records (log_every steps each) whose speed estimates the time left


@dataclass(frozen=True)
class RunStatus:
    name: str
    state: str                   # "done", "running", "stopped" or "not started"
    step: int = 0                # last logged step
    total: int | None = None     # steps of the whole run (None: its dataset is not here)
    maps_per_s: float | None = None
    minutes_left: float | None = None
    test_miou: float | None = None  # %, when done (or of its committed record, while it is trained again)
    holder: dict | None = None   # the lock file's {"pid", "host", ...} of who trains it, when running


def total_steps(config: dict) -> int | None:
    """epochs x (training maps // batch) of the config's dataset, None when the dataset is absent."""
    try:
        split = open_split(config["data"]["root"], config["data"]["train_split"], verify=False)
    except UserError:
        return None
    return config["train"]["epochs"] * (split.num_maps // config["train"]["batch_size"])


def _test_miou(folders, step) -> float | None:
    """Test mIoU (%) of the first folder whose metrics are of `step` (any step when step is None)."""
    for folder in folders:
        path = Path(folder) / f"metrics-{SPLIT}.json"
        if path.is_file():
            result = json.loads(path.read_text())
            if step is None or result["step"] == step:
                return 100 * result["all"]["mIoU"]
    return None


def run_status(run_dir, record_dir, config: dict, trainable: bool = True) -> RunStatus:
    """The state of one run (module docstring); record_dir: where `rsmp ablation` copies its record."""
    run_dir, name = Path(run_dir), Path(run_dir).name
    total = total_steps(config) if trainable else 0
    logs = read_log(run_dir) if (run_dir / LOG).is_file() else []
    step = max((r["step"] for r in logs), default=0)
    miou = _test_miou((run_dir, record_dir), total if trainable and total is not None else None)
    holder = locks.holder(run_dir) if run_dir.is_dir() else None
    training = holder is not None or (logs and total is not None and step < total)  # e.g. a record's run re-run
    if miou is not None and not training:  # test metrics of the last step (of any step without the dataset)
        return RunStatus(name, "done", total if total is not None else step, total, test_miou=miou)
    if not logs and holder is None:
        return RunStatus(name, "not started", 0, total)
    speeds = [r["maps_per_s"] for r in logs[-RECENT:] if "maps_per_s" in r]
    speed = float(np.mean(speeds)) if speeds else None
    left = None
    if speed and total is not None:
        left = (total - step) * config["train"]["batch_size"] / speed / 60
    return RunStatus(name, "running" if holder else "stopped", step, total, speed, left, miou, holder)


def campaign_status(protocol: str, runs_root, *, experiments="experiments", records="experiments/results/runs",
                    seeds=(0,), variants=None) -> list:
    """[RunStatus] of every run `rsmp ablation` would make with these arguments, in its order."""
    rows = []
    for variant, seed, config in plan_runs(protocol, experiments, seeds, variants):
        name = f"{protocol}-{variant}-s{seed}"
        trainable = build_model(config).trainable
        rows.append(run_status(Path(runs_root) / name, Path(records) / name, config, trainable))
    return rows


def status_table(rows: list) -> str:
    """Markdown: one line a run, then the counts and the training time left."""
    lines = ["| run | state | step | speed (maps/s) | time left (min) | test mIoU all % |", "|---|---|---|---|---|---|"]
    for r in rows:
        step = f"{r.step} / {r.total}" if r.total else (str(r.step) if r.step else "-")
        who = f" (pid {r.holder['pid']} on {r.holder['host']})" if r.holder else ""
        lines.append(f"| {r.name} | {r.state}{who} | {step} | "
                     f"{f'{r.maps_per_s:.1f}' if r.maps_per_s else '-'} | "
                     f"{f'{r.minutes_left:.0f}' if r.minutes_left is not None else '-'} | "
                     f"{f'{r.test_miou:.2f}' if r.test_miou is not None else '-'} |")
    counts = {state: sum(r.state == state for r in rows) for state in ("done", "running", "stopped", "not started")}
    known = [r.minutes_left for r in rows if r.minutes_left is not None]
    lines += ["", ", ".join(f"{n} {state}" for state, n in counts.items()) + f" of {len(rows)} runs"
              + (f"; the running and stopped ones need about {sum(known) / 60:.1f} h of training more at their "
                 "recent speeds" if known else "") + "."]
    return "\n".join(lines) + "\n"
