"""`rsmp ablation`: every run the map-prediction tables need, one after another, then the tables.

    run_ablation("cpu", runs_root="runs")   # runs/cpu-<variant> for each variant in ABLATION

Restartable at any point: a finished run is skipped (its checkpoint is at the last step), an
unfinished one resumes from its checkpoint, and a run is (re-)evaluated on the test split only
when its metrics-test.json is missing or older than its checkpoint. Variants, protocols and
tables come from experiments/map_prediction.py; the configs from experiments/<protocol>.py.
"""

import json
from pathlib import Path

from rsmp_jax.configs import load_attribute
from rsmp_jax.eval.run import evaluate_run, metrics_path
from rsmp_jax.eval.tables import SPLIT, write_tables
from rsmp_jax.train.config import load_config
from rsmp_jax.train.loop import train


def run_ablation(protocol: str, runs_root, *, experiments="experiments", out_dir="experiments/results",
                 progress: bool = True) -> list:
    """-> the table files written."""
    spec_file = f"{experiments}/map_prediction.py"
    variants = load_attribute(spec_file, "ABLATION")
    for number, variant in enumerate(variants, start=1):
        config = load_config(f"{experiments}/{protocol}.py:{variant}")
        run_dir = Path(runs_root) / f"{protocol}-{variant}"
        print(f"[{number}/{len(variants)}] {config['name']} -> {run_dir}", flush=True)
        summary = train(config, run_dir, progress=progress)
        metrics = metrics_path(run_dir, SPLIT)
        if not metrics.is_file() or json.loads(metrics.read_text())["step"] != summary["step"]:
            result = evaluate_run(run_dir, SPLIT, progress=progress)
            print(f"    {SPLIT}: mIoU {100 * result['all']['mIoU']:.2f}  mF1 {result['all']['mF1']:.4f}  "
                  f"mAcc {100 * result['all']['mAcc']:.2f}", flush=True)
    return write_tables(load_attribute(spec_file, "TABLES"), runs_root, protocol, out_dir)
