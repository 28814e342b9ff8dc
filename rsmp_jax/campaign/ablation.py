"""`rsmp ablation`: the runs the map-prediction tables need, one after another, then the tables.

    run_ablation("cpu", runs_root="runs", seeds=(0, 1, 2), variants=("m0", "m5"))
        # runs/cpu-<variant>-s<seed> for each chosen variant and seed; returns the table files written

Restartable at any point and runnable in parts: a finished run is skipped (its checkpoint is at the
last step), an unfinished one resumes from its checkpoint, and a run is (re-)evaluated on the test
split only when its metrics-test.json is missing or older than its checkpoint. A run stopped by SIGINT
or SIGTERM ends the campaign there (rsmp_jax.errors.Stopped, exit code 130 / 143): it is neither tested
nor recorded, and the same command resumes it. Along each run the
val split is scored about CURVE_POINTS times (a protocol's "curve_points" in
map_prediction.PROTOCOLS, where it gives one) (curve-val.jsonl, the training curves). Each finished
run's record (config.json, log.jsonl, curve-val.jsonl, metrics-test.json/.md; no checkpoint) is
copied to `records`, where
the committed tables link and from where `rsmp tables` rebuilds them. Variants without anything to
train (no_prediction) run once, as seed 0. Variants, protocols and tables come from
experiments/map_prediction.py; the configs from experiments/<protocol>.py; the seed is the
config's train.seed.
"""

import json
from pathlib import Path

from rsmp_jax.configs import load_attribute
from rsmp_jax.errors import Stopped, UserError
from rsmp_jax.eval.evaluator import RULE, SUBSETS, Evaluator
from rsmp_jax.eval.run import evaluate_run, metrics_path
from rsmp_jax.eval.tables import CURVE, SPLIT, read_curve, write_tables
from rsmp_jax.files import write_text
from rsmp_jax.train.config import load_config
from rsmp_jax.train.loop import build_model, open_checked_split, train
from rsmp_jax.train.rundir import CONFIG, LOG

RECORD_FILES = (CONFIG, LOG, CURVE, f"metrics-{SPLIT}.json", f"metrics-{SPLIT}.md")
CURVE_POINTS = 6  # val evaluations along a run, for the training curves


def plan_runs(protocol: str, experiments, seeds, variants=None) -> list:
    """[(variant, seed, config)] in order: each variant over its seeds (by default the tables' rows, the
    lambda sweep last; any variant of map_prediction.VARIANTS when named)."""
    known = tuple(load_attribute(f"{experiments}/map_prediction.py", "VARIANTS"))
    chosen = tuple(variants) if variants else load_attribute(f"{experiments}/map_prediction.py", "ABLATION")
    unknown = [v for v in chosen if v not in known]
    if unknown:
        raise UserError(f"--variants: unknown {', '.join(unknown)} (known: {', '.join(known)})")
    if not seeds or any(not isinstance(s, int) or s < 0 for s in seeds):
        raise UserError(f"--seeds: expected non-negative integers, got {list(seeds)}")
    runs = []
    for variant in chosen:
        config = load_config(f"{experiments}/{protocol}.py:{variant}")
        for seed in (seeds if config["model"]["name"] != "no_prediction" else (0,)):
            runs.append((variant, seed, {**config, "train": {**config["train"], "seed": seed}}))
    return runs


def val_curve(config: dict, run_dir: Path, points: int = CURVE_POINTS):
    """An on_checkpoint callback that scores the val split about `points` times along the run (at
    checkpoints) and keeps run_dir/curve-val.jsonl: one {"step", "all_mIoU", ..., "unobserved_mAcc"}
    a line (`curve_point`: "rule_*" too on a control dataset). Steps already in the file (a resumed run) are not scored again."""
    evaluator = Evaluator(open_checked_split(config, "val"), build_model(config), config["train"]["eval_batch_size"])
    every_checkpoint = config["train"]["checkpoint_every"]
    path = Path(run_dir) / CURVE

    def record(step, total, params, state):
        every = every_checkpoint * max(1, round(total / points / every_checkpoint))
        curve = read_curve(run_dir)
        if (step % every and step != total) or any(point["step"] == step for point in curve):
            return
        result = evaluator.run(params, state)
        curve.append({"step": step, **curve_point(result)})
        write_text(path, "".join(json.dumps(point) + "\n" for point in curve))

    return record


def curve_point(result: dict) -> dict:
    """An eval result -> its curve entries: mIoU, mF1 and mAcc of the cells all and unobserved, and on a
    control dataset (rsmp_jax.data.control) the same of the rule cells with their accuracy."""
    point = {f"{subset}_{key}": result[subset][key] for subset in SUBSETS for key in ("mIoU", "mF1", "mAcc")}
    if RULE in result:
        point.update({f"{RULE}_{key}": result[RULE][key] for key in ("mIoU", "mF1", "mAcc", "pixel_acc")})
    return point


def copy_record(run_dir: Path, records: Path) -> None:
    target = records / run_dir.name
    target.mkdir(parents=True, exist_ok=True)
    for name in RECORD_FILES:
        if (run_dir / name).is_file():
            write_text(target / name, (run_dir / name).read_text())


def run_ablation(protocol: str, runs_root, *, experiments="experiments", out_dir="experiments/results",
                 records="experiments/results/runs", seeds=(0,), variants=None, progress: bool = True) -> list:
    """-> the table files written (from all records of `protocol`, not only this call's runs)."""
    runs = plan_runs(protocol, experiments, seeds, variants)
    points = load_attribute(f"{experiments}/map_prediction.py", "PROTOCOLS").get(protocol, {}).get("curve_points",
                                                                                                  CURVE_POINTS)
    for number, (variant, seed, config) in enumerate(runs, start=1):
        run_dir = Path(runs_root) / f"{protocol}-{variant}-s{seed}"
        print(f"[{number}/{len(runs)}] {config['name']} seed {seed} -> {run_dir}", flush=True)
        on_checkpoint = val_curve(config, run_dir, points) if build_model(config).trainable else None
        summary = train(config, run_dir, progress=progress, on_checkpoint=on_checkpoint)
        if summary.get("stopped"):  # an unfinished run is neither tested nor recorded, and the campaign ends here
            raise Stopped(f"{run_dir}: stopped ({summary['stopped']}) at step {summary['step']} of "
                          f"{summary['total_steps']}, checkpoint saved; nothing tested or recorded, no tables "
                          "written; the same command resumes", summary["stopped"])
        metrics = metrics_path(run_dir, SPLIT)
        if not metrics.is_file() or json.loads(metrics.read_text())["step"] != summary["step"]:
            result = evaluate_run(run_dir, SPLIT, progress=progress)
            print(f"    {SPLIT}: mIoU {100 * result['all']['mIoU']:.2f}  mF1 {result['all']['mF1']:.4f}  "
                  f"mAcc {100 * result['all']['mAcc']:.2f}", flush=True)
        copy_record(run_dir, Path(records))
    return write_tables(load_attribute(f"{experiments}/map_prediction.py", "TABLES"), records, protocol, out_dir)
