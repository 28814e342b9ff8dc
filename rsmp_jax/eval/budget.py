"""Does the training budget change the sign of M5 - M0? (issue 31, item 4)

The same protocol at 1x, 2x and 4x its training steps (BUDGETS: the protocols of
experiments/map_prediction.py, `cpu` and its `cpu_2x`, `cpu_4x`), M0 and M5 over seeds, from the run
records: each run's final val mIoU (the last point of its curve-val.jsonl) and its test mIoU (all
cells), the gap with 2 standard errors of the difference of the means, each run's final training
cross-entropy (whether a gap is one of fitting the training maps or of generalising), and the val curves.

    text, figure = budget_table(records_root, out_dir)
"""

import numpy as np

from rsmp_jax.eval.figures import save_curves
from rsmp_jax.eval.tables import collect_runs, curves, read_curve, summary
from rsmp_jax.train.rundir import final_mean, read_log

BUDGETS = (("1x", "cpu"), ("2x", "cpu_2x"), ("4x", "cpu_4x"))
PAIR = ("m5", "m0")   # (better as the paper claims, worse)


def _final_val(runs: list) -> list:
    return [read_curve(run_dir)[-1]["all_mIoU"] for run_dir, _, _ in runs if read_curve(run_dir)]


def gap_cell(better: list, worse: list) -> str:
    """'+g (2 SE s): verdict' of mean(better) - mean(worse), values as fractions, printed in %."""
    if len(better) < 2 or len(worse) < 2:
        return "-" if not (better and worse) else f"{100 * (np.mean(better) - np.mean(worse)):+.2f} (n < 2)"
    gap = float(np.mean(better) - np.mean(worse))
    se = float(np.sqrt(np.var(better, ddof=1) / len(better) + np.var(worse, ddof=1) / len(worse)))
    word = "holds" if gap > 2 * se else "reversed" if gap < -2 * se else "not resolved"
    return f"{100 * gap:+.2f} (2 SE {200 * se:.2f}): {word}"


def _values_cell(values: list, scale: float = 100.0, digits: int = 2) -> str:
    if not values:
        return "not run"
    spread = f" ± {scale * np.std(values, ddof=1):.{digits}f}" if len(values) > 1 else ""
    return f"{scale * np.mean(values):.{digits}f}{spread} ({len(values)})"


def budget_table(records_root, out_dir, budgets=BUDGETS, pair=PAIR):
    """-> (Markdown, the figure's path or None); the figure: val mIoU and training CE against step."""
    better, worse = pair
    lines = ["| budget | protocol | steps | M0 val | M5 val | M5 - M0, val | M0 test | M5 test | M5 - M0, test "
             "| M0 train CE | M5 train CE |",
             "|---|---|---:|---|---|---|---|---|---|---|---|"]
    val_curves, ce_curves = {}, {}
    for label, protocol in budgets:
        runs = collect_runs(records_root, protocol)
        rows = {v: runs.get(v, []) for v in pair}
        steps = max((result["step"] for v in pair for _, result, _ in rows[v]), default=None)
        val = {v: _final_val(rows[v]) for v in pair}
        test = {v: [result["all"]["mIoU"] for _, result, _ in rows[v]] for v in pair}
        train_ce = {v: [ce for ce in (final_mean(d, "ce") for d, _, _ in rows[v]) if ce is not None] for v in pair}
        lines.append(f"| {label} | {protocol} | {steps or '-'} | {_values_cell(val[worse])} | {_values_cell(val[better])} | "
                     f"{gap_cell(val[better], val[worse])} | {_values_cell(test[worse])} | {_values_cell(test[better])} | "
                     f"{gap_cell(test[better], test[worse])} | {_values_cell(train_ce[worse], 1.0, 3)} | "
                     f"{_values_cell(train_ce[better], 1.0, 3)} |")
        for v in (worse, better):
            if rows[v]:
                name = f"{v.upper()} {label}"
                val_curves[name] = curves(rows[v], lambda d: {p["step"]: p["all_mIoU"] for p in read_curve(d)})
                ce_curves[name] = curves(rows[v], lambda d: {r["step"]: r["ce"] for r in read_log(d) if "ce" in r})
    text = "\n".join(lines) + ("\n\nmIoU over all cells in %, mean ± sample std (n seeds); val: each run's last "
                               "val-curve point; 'holds' / 'reversed' = the gap beyond 2 standard errors of the "
                               "difference of the means; train CE: the pixel cross-entropy each run logged on "
                               "its training batches, the mean of its last 300 steps (M5's loss weighs it by lambda and its L_A "
                               "by 1 - lambda).\n")
    figure = None
    if any(len(s) for s, _ in val_curves.values()):
        figure = out_dir / "budget-curves.png"
        save_curves(figure, val_curves, ce_curves, "M0 and M5 at 1x, 2x and 4x the cpu protocol's steps, mean over seeds")
        text += "\n![val mIoU and training cross-entropy against step](budget-curves.png)\n"
    return text, figure
