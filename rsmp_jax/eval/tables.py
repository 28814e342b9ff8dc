"""`rsmp tables`: the paper's Tables 1-3 filled from run directories, the paper's numbers beside.

    write_tables(TABLES, runs_root, protocol, out_dir)   # -> [written paths]

TABLES (experiments/map_prediction.py) maps a table name to {"title", "rows": [(label, variant,
description, (paper mIoU %, paper mF1, paper mAcc %))], "orderings": [(claim, [(better, worse)
variant pairs])], "deterministic": variants without seed noise, optionally "summary_label": how
`rsmp summary` names its rows, "class_gaps": [(variant, other)] pairs whose per-class IoU
differences are listed under the orderings (`class_gaps`), and "choose_on_val": the variants among
which the table names the best on val (`val_choice`: the last point of each run's val curve, since
settings are chosen on val, never on test)}. The run directories under
`runs_root` fill the row of their config's variant, one per seed (train.seed), when their
config's protocol is `protocol` and they hold metrics-test.json; a row prints mean ± sample std
and n, and each claimed ordering gets a verdict (`verdict`); a row without runs says "not run".
Our numbers are never typed in.
A table with "figures": ("iou", "acc") also gets <name>-iou.png, <name>-acc.png: per-class bars of
its runs, like the paper's Figs. 6-7. Every table whose runs have val curves gets <name>-curves.png
(val mIoU and training cross-entropy against step, mean over seeds). A table with "panels": True
also links the qualitative figures of `rsmp figures` (figures.PANELS, Figs. 8-9, made from run
directories with checkpoints) when they are in out_dir. The figures are shown under the table.
"""

import json
import os
from pathlib import Path

import numpy as np

from rsmp_jax.classes import NAMES
from rsmp_jax.errors import UserError
from rsmp_jax.eval.figures import PANELS, save_curves, save_per_class_bars
from rsmp_jax.eval.report import fmt
from rsmp_jax.files import write_text
from rsmp_jax.train.rundir import read_config, read_log

SPLIT = "test"
CURVE = "curve-val.jsonl"  # val scores along a run (rsmp_jax.campaign.ablation.val_curve)
BEYOND_PAPER = ("objects_through_walls", "ece")  # columns after the paper's (rsmp_jax.eval.metrics)
METRIC_NAMES = {"iou": "IoU", "f1": "F1", "acc": "Acc"}


def collect_runs(runs_root, protocol: str) -> dict:
    """-> {variant: [(run_dir, eval result, seed), ...] by seed} for the evaluated runs of `protocol`."""
    found = {}
    for config_path in sorted(Path(runs_root).glob("*/config.json")):
        run_dir = config_path.parent
        config = read_config(run_dir)
        metrics = run_dir / f"metrics-{SPLIT}.json"
        if config.get("protocol") != protocol or not metrics.is_file():
            continue
        variant, seed = config["variant"], config.get("train", {}).get("seed")
        runs = found.setdefault(variant, [])
        twin = next((r for r in runs if r[2] == seed), None)
        if twin is not None:
            raise UserError(f"{runs_root}: two runs of {protocol}.py:{variant} with seed {seed} ({twin[0]} and "
                            f"{run_dir}); move one away")
        runs.append((run_dir, json.loads(metrics.read_text()), seed))
    return {variant: sorted(runs, key=lambda r: (r[2] is None, r[2])) for variant, runs in found.items()}


def read_curve(run_dir) -> list:
    """The [{"step", "all_mIoU", ...}] of run_dir/curve-val.jsonl, in step order ([] if none)."""
    path = Path(run_dir) / CURVE
    if not path.is_file():
        return []
    return sorted((json.loads(line) for line in path.read_text().splitlines() if line.strip()), key=lambda p: p["step"])


def curves(seeds: list, read) -> tuple:
    """(steps, mean over seeds) of the points `read(run_dir)` -> {step: value} that all seeds share."""
    per_run = [read(run_dir) for run_dir, _, _ in seeds]
    steps = sorted(set.intersection(*(set(points) for points in per_run))) if per_run else []
    return steps, [float(np.mean([points[s] for points in per_run])) for s in steps]


def summary(runs: list, subset: str, key: str) -> tuple:
    """(mean, sample standard deviation or None for one run, n) of a metric over seeds; a mean of
    None when a run lacks the metric (evaluated before it existed) or has it undefined."""
    values = [result[subset].get(key) for _, result, _ in runs]
    if any(v is None for v in values):
        return None, None, len(values)
    values = np.array(values, float)
    return float(values.mean()), (float(values.std(ddof=1)) if len(values) > 1 else None), len(values)


def per_class(runs: list, metric: str, reduce) -> list:
    """Per-class `metric` over all cells reduced over seeds (np.mean, or a std with ddof=1 for two
    or more seeds); None for a class absent from the truth."""
    per_run = [result["all"][metric] for _, result, _ in runs]
    return [None if any(v[c] is None for v in per_run) else float(reduce([v[c] for v in per_run]))
            for c in range(len(per_run[0]))]


def mean_std(runs: list, subset: str, key: str) -> str:
    mean, std, _ = summary(runs, subset, key)
    return fmt(mean, key) + ("" if std is None else f" ± {fmt(std, key)}")


def verdict(runs: dict, pairs, deterministic=()) -> str:
    """Does every (better, worse) pair hold on test mIoU over all cells, by more than 2 standard
    errors of the difference of means? -> "holds", "reversed: ...", "not resolved: ..." or "not run";
    after the worst group, the other pairs follow in parentheses ("not resolved: ...; holds: ...")."""
    missing = sorted({v for pair in pairs for v in pair if v not in runs})
    if missing:
        return f"not run ({', '.join(missing)} missing)"
    notes, reversed_, held = [], [], []
    for better, worse in pairs:
        (m1, s1, n1), (m2, s2, n2) = summary(runs[better], "all", "mIoU"), summary(runs[worse], "all", "mIoU")
        spreads = [0.0 if v in deterministic else s for v, s in ((better, s1), (worse, s2))]
        if None in spreads:
            notes.append(f"{better} - {worse} = {100 * (m1 - m2):+.2f} with n = {n1}, {n2}")
            continue
        se = float(np.sqrt(spreads[0] ** 2 / n1 + spreads[1] ** 2 / n2))
        gap = f"{better} - {worse} = {100 * (m1 - m2):+.2f} (2 SE = {200 * se:.2f})"
        (held if m1 - m2 > 2 * se else reversed_ if m2 - m1 > 2 * se else notes).append(gap)
    if not (reversed_ or notes):
        return "holds"
    groups = [("reversed", reversed_), ("not resolved", notes), ("holds", held)]
    head, *rest = [f"{name}: {'; '.join(gaps)}" for name, gaps in groups if gaps]
    return head + (f" ({'; '.join(rest)})" if rest else "")


def class_gaps(runs: dict, variant: str, other: str, most: int = 5) -> str:
    """Where `variant` and `other` differ class by class: the per-class IoU over all cells (mean over
    seeds) of variant minus other, in points, its `most` largest losses and gains, and their mean
    over the classes both have, which is the gap of the mean mIoU when every run scores the same classes."""
    if variant not in runs or other not in runs:
        return f"{variant} - {other} per class: not run ({', '.join(v for v in (variant, other) if v not in runs)} missing)"
    ours, theirs = per_class(runs[variant], "iou", np.mean), per_class(runs[other], "iou", np.mean)
    gaps = sorted((100 * (a - b), NAMES[c]) for c, (a, b) in enumerate(zip(ours, theirs))
                  if a is not None and b is not None)
    listed = lambda items: ", ".join(f"{name} {gap:+.2f}" for gap, name in items)
    losses, gains = [g for g in gaps if g[0] < 0][:most], [g for g in gaps[::-1] if g[0] > 0][:most]
    lower = sum(gap < 0 for gap, _ in gaps)
    return (f"{variant} - {other} per class (IoU over all cells, points, mean over seeds): lower on {lower} of "
            f"the {len(gaps)} classes; largest losses {listed(losses) or 'none'}; largest gains "
            f"{listed(gains) or 'none'}; their mean, {np.mean([g for g, _ in gaps]):+.2f}, is the mIoU gap")


def final_val(seeds: list) -> list:
    """The last val-curve point ({"all_mIoU", "unobserved_mIoU", ...}) of each run that has a curve."""
    return [curve[-1] for curve in (read_curve(run_dir) for run_dir, _, _ in seeds) if curve]


def val_choice(table: dict, runs: dict) -> list:
    """Markdown lines: every row's final val mIoU (all, unobserved; mean ± std over seeds) and the
    best on val (all cells, mean) among table["choose_on_val"]."""
    def cell(values):
        if not values:
            return "-"
        std = f" ± {100 * np.std(values, ddof=1):.2f}" if len(values) > 1 else ""
        return f"{100 * np.mean(values):.2f}{std}"

    lines = ["", "Chosen on val (settings are never chosen on test): each run's last val-curve point, mIoU in %, "
             "mean ± std over seeds:", "", "| method | n | val mIoU all | val mIoU unobs. |", "|---|---|---|---|"]
    means = {}
    for label, variant, _, _ in table["rows"]:
        points = final_val(runs.get(variant, []))
        values = [p["all_mIoU"] for p in points]
        if values:
            means[variant] = (float(np.mean(values)), label)
        lines.append(f"| {label} | {len(values)} | {cell(values)} | {cell([p['unobserved_mIoU'] for p in points])} |")
    candidates = [means[v] for v in table["choose_on_val"] if v in means]
    missing = [v for v in table["choose_on_val"] if v not in means]
    best = max(candidates) if candidates else None
    lines += ["", f"- best on val among {', '.join(table['choose_on_val'])}: "
              + (f"{best[1]} ({100 * best[0]:.2f})" if best else "none run")
              + (f" ({', '.join(missing)} not run)" if missing else "")]
    return lines


def table_markdown(table: dict, runs: dict, protocol: str, out_dir, figures=()) -> str:
    """The table's Markdown; figures = [(caption, path)] shown under it."""
    lines = [f"# {table['title']}: protocol `{protocol}`", "",
             f"Ours: {SPLIT} split of our simulated dataset (generated by `rsmp tables` from the run "
             "directories linked below), mean ± sample standard deviation over n seeds; paper: its "
             "MP3D/Habitat dataset, one run, so only the orderings compare. mIoU and mAcc in %, mF1 as a "
             "fraction; means over the classes present in the ground truth; 'all' counts every cell, "
             "'unobs.' only cells unobserved in the input. Beyond the paper (docs/training.md), all cells, "
             "in %: walls = objects through walls (predicted object cells that are structure or void in the "
             "truth), ECE = expected calibration error of the top-1 probability.", "",
             "| method | | n | mIoU all | mF1 all | mAcc all | mIoU unobs. | mF1 unobs. | mAcc unobs. "
             "| walls | ECE | paper mIoU | paper mF1 | paper mAcc | runs |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, variant, description, paper in table["rows"]:
        if variant in runs:
            seeds = runs[variant]
            ours = [str(len(seeds))] + [mean_std(seeds, subset, key) for subset in ("all", "unobserved")
                                        for key in ("mIoU", "mF1", "mAcc")]
            ours += [mean_std(seeds, "all", key) for key in BEYOND_PAPER]
            link = ", ".join(f"[{run_dir.name}]({os.path.relpath(run_dir, out_dir)}) (step {result['step']})"
                             for run_dir, result, _ in seeds)
        else:
            ours, link = ["0", "not run"] + [""] * (5 + len(BEYOND_PAPER)), ""
        theirs = [f"{paper[0]:.2f}", f"{paper[1]:.4f}", f"{paper[2]:.2f}"] if paper else ["-"] * 3
        lines.append(f"| {label} | {description} | " + " | ".join(ours + theirs) + f" | {link} |")
    orderings = table.get("orderings", ())
    if orderings:
        lines += ["", "The paper's orderings here (test mIoU, all cells; 'holds' = every gap above 2 standard "
                  "errors of the difference of the means):", ""]
        lines += [f"- {claim}: {verdict(runs, pairs, table.get('deterministic', ()))}" for claim, pairs in orderings]
    pairs = table.get("class_gaps", ())
    if pairs:
        lines += ["", "Where the rows differ, class by class:", ""]
        lines += [f"- {class_gaps(runs, variant, other)}" for variant, other in pairs]
    if table.get("choose_on_val"):
        lines += val_choice(table, runs)
    for caption, path in figures:
        lines += ["", f"{caption}:", "", f"![{Path(path).name}]({os.path.relpath(path, out_dir)})"]
    return "\n".join(lines) + "\n"


def table_figures(name: str, table: dict, runs: dict, protocol: str, out_dir: Path) -> list:
    """Write the table's figures from its runs -> [(caption, path)], with the Figs. 8-9 found in out_dir."""
    rows = [(label, runs[variant]) for label, variant, _, _ in table["rows"] if variant in runs]
    figures = []
    val = {label: curves(seeds, lambda d: {p["step"]: p["all_mIoU"] for p in read_curve(d)}) for label, seeds in rows}
    ce = {label: curves(seeds, lambda d: {r["step"]: r["ce"] for r in read_log(d) if "ce" in r}) for label, seeds in rows}
    if any(steps for steps, _ in val.values()):
        figures.append(("Training curves: val mIoU (all cells) and training cross-entropy against step, mean over seeds",
                        out_dir / f"{name}-curves.png"))
        save_curves(figures[-1][1], val, ce, f"{table['title']}: protocol {protocol}, mean over seeds")
    for metric in table.get("figures", ()):
        series = {label: per_class(seeds, metric, np.mean) for label, seeds in rows}
        errors = {label: per_class(seeds, metric, lambda v: np.std(v, ddof=1)) for label, seeds in rows
                  if len(seeds) > 1}
        if series:
            caption = f"Per-class {METRIC_NAMES[metric]}, all cells (mean over seeds, bars: sample std)"
            figures.append((caption, out_dir / f"{name}-{metric}.png"))
            save_per_class_bars(figures[-1][1], series, METRIC_NAMES[metric],
                                f"{table['title']}: {caption.lower()}, protocol {protocol}", errors)
    if table.get("panels"):
        figures += [(caption, out_dir / file) for file, caption in PANELS if (out_dir / file).is_file()]
    return figures


def results_dir(protocol: str) -> str:
    """Where a protocol's tables and figures go by default: the cpu protocol's are the project's main
    results (experiments/results), every other protocol's sit in a folder of their own below it."""
    return "experiments/results" if protocol == "cpu" else f"experiments/results/{protocol}"


def write_tables(tables: dict, runs_root, protocol: str, out_dir) -> list:
    """Write each table's Markdown and figures -> their paths (Figs. 8-9 are only linked, not written)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = collect_runs(runs_root, protocol)
    written = []
    for name, table in tables.items():
        figures = table_figures(name, table, runs, protocol, out_dir)
        path = out_dir / f"{name}.md"
        write_text(path, table_markdown(table, runs, protocol, out_dir, figures))
        written += [path] + [figure for _, figure in figures if figure.name not in dict(PANELS)]
    return written
