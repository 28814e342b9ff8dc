"""Where SSCNav's rows lose to No Prediction, cell set by cell set, from the committed test records
alone (no model, no data; issue 32).

    .venv/bin/python benchmarks/sscnav_cells.py [--records experiments/results/runs]
        [--protocols cpu,cpu_wide] [--variants sscnav,sscnav_zero_init,...] [--out experiments/results/sscnav/cells.md]

A record's metrics-test.json holds, per class and per cell set (all cells, cells unobserved in the
input), the support, Acc = TP / support and IoU = TP / (TP + FP + FN), so TP, FN and FP follow
(FP only where IoU > 0; where IoU is 0 the class's FP are left at 0, and the cells so left out, the
split's cells minus every counted TP and FP, are printed: a few tens in millions). The observed
cells' counts are all cells' minus the unobserved cells'. From them, per run: mIoU over the
observed cells, over all cells with void left out of the mean, and over all cells of the composite
that keeps the input where it was observed (No Prediction's prediction there) and takes the run's
prediction elsewhere. Each recomputed mIoU is checked against the recorded one (a
mismatch over 0.01 points raises). Rewrites --out whole.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from rsmp_jax.classes import NAMES, VOID
from rsmp_jax.errors import UserError
from rsmp_jax.files import write_text

SUBSETS = ("all", "unobserved")
VARIANTS = ("sscnav", "sscnav_zero_init", "sscnav_recipe", "sscnav_recipe_zero_init", "m0")
TOLERANCE = 1e-4  # recomputed against recorded mIoU, as a fraction


def read_counts(path: Path) -> dict:
    """metrics-test.json -> {subset: {"tp", "fn", "fp" (C,) float arrays, "cells", "left_out", "mIoU"}}."""
    try:
        record = json.loads(path.read_text())
        out = {}
        for subset in SUBSETS:
            s = record[subset]
            support = np.asarray(s["support"], np.float64)
            acc = np.asarray([a or 0.0 for a in s["acc"]], np.float64)
            iou = np.asarray([i or 0.0 for i in s["iou"]], np.float64)
            tp = np.round(acc * support)
            fp = np.where(iou > 0, np.round(tp / np.where(iou > 0, iou, 1.0) - support), 0.0)
            out[subset] = {"tp": tp, "fn": support - tp, "fp": fp, "cells": s["cells"],
                           "left_out": s["cells"] - tp.sum() - fp.sum(), "mIoU": s["mIoU"]}
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise UserError(f"{path}: not a test record with per-class support, acc and iou ({error})") from None
    return out


def mean_iou(counts: dict, skip=()) -> float:
    """mIoU (fraction) over the classes present in the truth, but those in `skip`."""
    support = counts["tp"] + counts["fn"]
    keep = (support > 0) & ~np.isin(np.arange(len(support)), skip)
    union = counts["tp"] + counts["fn"] + counts["fp"]
    return float(np.mean(counts["tp"][keep] / union[keep]))


def combine(a: dict, b: dict, sign: float = 1.0) -> dict:
    """The counts of a + sign * b (the observed cells: all - unobserved; a composite: observed + unobserved)."""
    return {key: a[key] + sign * b[key] for key in ("tp", "fn", "fp")}


def run_row(name: str, counts: dict, baseline: dict) -> dict:
    observed = combine(counts["all"], counts["unobserved"], -1.0)
    for subset in SUBSETS:
        if abs(mean_iou(counts[subset]) - counts[subset]["mIoU"]) > TOLERANCE:
            raise UserError(f"{name}: the {subset} mIoU recomputed from per-class Acc and IoU differs from the record's")
    baseline_observed = combine(baseline["all"], baseline["unobserved"], -1.0)
    composite = combine(baseline_observed, counts["unobserved"])
    return {"run": name, "all": mean_iou(counts["all"]), "unobserved": mean_iou(counts["unobserved"]),
            "observed": mean_iou(observed), "all_no_void": mean_iou(counts["all"], (VOID,)),
            "composite": mean_iou(composite), "composite_no_void": mean_iou(composite, (VOID,)),
            "left_out": int(max(counts[s]["left_out"] for s in SUBSETS))}


def report(rows_by_protocol: dict, shares: dict, command: str) -> str:
    lines = ["# SSCNav against No Prediction, cell set by cell set (issue 32)", "",
             f"Command: `{command}` (from the committed test records; no model is run)", ""]
    for protocol, rows in rows_by_protocol.items():
        share = shares[protocol]
        lines += [f"## {protocol}", "",
                  f"Test cells: {share['cells']:,}; observed in the input {100 * share['observed']:.1f} %; "
                  f"void {100 * share['void']:.1f} %, of which {100 * share['void_unobserved']:.3f} % unobserved.", "",
                  "| run | mIoU all | unobserved | observed | all, void left out | observed from the input, "
                  "the rest the run's | the same, void left out | cells left out |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        lines += [f"| {r['run']} | {100 * r['all']:.2f} | {100 * r['unobserved']:.2f} | {100 * r['observed']:.2f} | "
                  f"{100 * r['all_no_void']:.2f} | {100 * r['composite']:.2f} | {100 * r['composite_no_void']:.2f} | "
                  f"{r['left_out']} |" for r in rows]
        lines.append("")
    lines += [f"Void is class {VOID} ({NAMES[VOID]}). \"Observed from the input\" is No Prediction's prediction on "
              "the observed cells (the argmax of the input map), so for No Prediction itself that column repeats "
              "its all-cells mIoU (a check of the bookkeeping).", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", default="experiments/results/runs")
    parser.add_argument("--protocols", default="cpu,cpu_wide")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--out", default="experiments/results/sscnav/cells.md")
    args = parser.parse_args()
    records = Path(args.records)
    rows_by_protocol, shares = {}, {}
    for protocol in [p.strip() for p in args.protocols.split(",") if p.strip()]:
        baseline_path = records / f"{protocol}-no_prediction-s0" / "metrics-test.json"
        baseline = read_counts(baseline_path)
        rows = [run_row(f"{protocol}-no_prediction-s0", baseline, baseline)]
        for variant in [v.strip() for v in args.variants.split(",") if v.strip()]:
            for run in sorted(records.glob(f"{protocol}-{variant}-s*")):
                if (run / "metrics-test.json").is_file():
                    rows.append(run_row(run.name, read_counts(run / "metrics-test.json"), baseline))
        all_cells, unobserved = baseline["all"], baseline["unobserved"]
        void_cells = all_cells["tp"][VOID] + all_cells["fn"][VOID]
        shares[protocol] = {"cells": all_cells["cells"], "observed": 1 - unobserved["cells"] / all_cells["cells"],
                            "void": void_cells / all_cells["cells"],
                            "void_unobserved": (unobserved["tp"][VOID] + unobserved["fn"][VOID]) / void_cells}
        rows_by_protocol[protocol] = rows
    command = (f"benchmarks/sscnav_cells.py --records {args.records} --protocols {args.protocols} "
               f"--variants {args.variants}")
    write_text(Path(args.out), report(rows_by_protocol, shares, command))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
