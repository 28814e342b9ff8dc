"""`rsmp summary`: every row of Tables 1-3 for several protocols in one table, from run records.

    text = summary_markdown(TABLES, runs_root, ("cpu", "cpu_wide"), out_dir)   # Markdown, links relative to out_dir
    replace_block(readme_text, text)                                           # the README's copy of it

One row per variant, in the order of TABLES (a variant in several tables keeps its first label; a
table's "summary_label" formats its labels, e.g. "lambda {}"): the paper's test mIoU over all cells
and, per protocol, ours as mean ± sample std (n seeds); then each claimed ordering's verdict per
protocol (`tables.verdict`), M0's ratio to No Prediction (issue 11's 1.4x target) and each row's
training time a run (`train_minutes`). The numbers
come from the records only, as in `rsmp tables`; the README carries the same text between
README_BEGIN and README_END, rewritten by `rsmp summary --readme` (a test holds the two equal).
"""

import os
from pathlib import Path

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.eval.tables import collect_runs, mean_std, results_dir, summary, verdict
from rsmp_jax.train.rundir import LOG, read_config, read_log

README_BEGIN = "<!-- results summary: written by `make tables` (rsmp summary), do not edit by hand -->"
README_END = "<!-- end of results summary -->"
DEFAULT_PROTOCOLS = ("cpu", "cpu_wide")
BASELINE, REFERENCE = "no_prediction", "m0"  # the ratio line: M0 over No Prediction
TARGET_RATIO = 1.4  # issue 11: a trained M0 beats No Prediction by at least 40 % (the paper: 49 %)
PAUSE_S = 300.0  # a gap this long between two log records is a stop (a session's end), not training


def summary_rows(tables: dict) -> list:
    """[(label, variant, paper mIoU % or None)], each variant once, in the tables' order."""
    rows = {}
    for table in tables.values():
        for label, variant, _, paper in table["rows"]:
            if variant not in rows:
                rows[variant] = (table.get("summary_label", "{}").format(label), variant, paper[0] if paper else None)
    return list(rows.values())


def cell(runs: list) -> str:
    """'mean ± std (n)' of test mIoU over all cells, in %."""
    return f"{mean_std(runs, 'all', 'mIoU')} ({len(runs)})"


def train_minutes(run_dir) -> float | None:
    """Minutes of training in a run's log: the sum of the gaps between consecutive records' times,
    gaps over PAUSE_S (the run stopped, then resumed) left out, so compilation after a resume and the
    final test evaluation are not counted; None without a log (No Prediction)."""
    times = np.array([r["time"] for r in read_log(run_dir) if "time" in r]) if (Path(run_dir) / LOG).is_file() else []
    if len(times) < 2:
        return None
    gaps = np.diff(times)
    return float(gaps[gaps <= PAUSE_S].sum() / 60)


def minutes_cell(runs: list) -> str:
    """'median (min-max)' training minutes a run over seeds, '-' without logs."""
    minutes = [m for m in (train_minutes(run_dir) for run_dir, _, _ in runs) if m is not None]
    if not minutes:
        return "-"
    return f"{np.median(minutes):.0f}" + (f" ({min(minutes):.0f}-{max(minutes):.0f})" if len(minutes) > 1 else "")


def width_of(runs: dict) -> str:
    """' (width W)' of a protocol's trained runs, from their configs ('' if none says)."""
    for seeds in runs.values():
        for run_dir, _, _ in seeds:
            width = read_config(run_dir).get("model", {}).get("width")
            if width is not None:
                return f" (width {width:g})"
    return ""


def summary_markdown(tables: dict, runs_root, protocols=DEFAULT_PROTOCOLS, out_dir=".") -> str:
    """The summary (Markdown, no title: the README embeds it); links relative to out_dir."""
    found = {protocol: collect_runs(runs_root, protocol) for protocol in protocols}
    rows = summary_rows(tables)
    paper = {variant: miou for _, variant, miou in rows if miou}
    link = lambda protocol, name: os.path.relpath(Path(results_dir(protocol)) / f"{name}.md", out_dir)
    heads = [f"[{p}]({link(p, 'ablation')}){width_of(found[p])}" for p in protocols]
    lines = ["Test mIoU over all cells, % (mean ± sample std over n seeds, from the committed run records; "
             "the paper: one run on MP3D, so only the orderings compare). Full tables: "
             + "; ".join(f"{p}: " + ", ".join(f"[{name}]({link(p, name)})" for name in tables) for p in protocols) + ".",
             "", "| row | paper | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(protocols)]
    for label, variant, _ in rows:
        ours = [cell(found[p][variant]) if variant in found[p] else "not run" for p in protocols]
        lines.append(f"| {label} | {f'{paper[variant]:.2f}' if variant in paper else '-'} | " + " | ".join(ours) + " |")
    lines += ["", "| the paper's claim | " + " | ".join(protocols) + " |", "|---|" + "---|" * len(protocols)]
    for table in tables.values():
        for claim, pairs in table.get("orderings", ()):
            verdicts = [verdict(found[p], pairs, table.get("deterministic", ())) for p in protocols]
            lines.append(f"| {claim} | " + " | ".join(verdicts) + " |")
    ratios = []
    for p in protocols:
        base, ref = (summary(found[p][v], "all", "mIoU")[0] if v in found[p] else None for v in (BASELINE, REFERENCE))
        ratios.append(f"{p} {ref / base:.2f}x" if base and ref is not None else f"{p} not run")
    theirs = f"the paper: {paper[REFERENCE] / paper[BASELINE]:.2f}x; " if {REFERENCE, BASELINE} <= set(paper) else ""
    lines += ["", "'holds' = every gap above 2 standard errors of the difference of the means. "
              f"M0 (L2M) over No Prediction: {', '.join(ratios)} ({theirs}issue 11's target: {TARGET_RATIO}x)."]
    lines += ["", "Training time a run, minutes (median over seeds, range in brackets; from the logs' record times, "
              "single-threaded on one core of the 2-core CPU beside other work, compilation and the test evaluation "
              "left out):", "", "| row | " + " | ".join(protocols) + " |", "|---|" + "---|" * len(protocols)]
    for label, variant, _ in rows:
        timed = [minutes_cell(found[p][variant]) if variant in found[p] else "-" for p in protocols]
        if set(timed) != {"-"}:
            lines.append(f"| {label} | " + " | ".join(timed) + " |")
    return "\n".join(lines) + "\n"


def replace_block(text: str, block: str, begin: str = README_BEGIN, end_marker: str = README_END) -> str:
    """text with whatever lies between the lines begin and end_marker replaced by block."""
    start, end = text.find(begin), text.find(end_marker)
    if start < 0 or end < start:
        raise UserError(f"no block to replace: the file needs the two lines {begin!r} "
                        f"and {end_marker!r}, in that order")
    return text[:start + len(begin)] + "\n" + block + text[end:]


def read_block(text: str) -> str:
    """What lies between README_BEGIN and README_END ('' without them)."""
    start, end = text.find(README_BEGIN), text.find(README_END)
    return text[start + len(README_BEGIN) + 1:end] if 0 <= start < end else ""
