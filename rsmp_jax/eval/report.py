"""Markdown for metrics: one run's per-class table, and the paper's tables from many runs.

Numbers print as the paper prints them: mIoU and mAcc in percent with two decimals, mF1 as a
fraction with four.
"""

from rsmp_jax.classes import NAMES
from rsmp_jax.eval.evaluator import RULE, SUBSETS


def fmt(value, kind: str) -> str:
    if value is None:
        return "-"
    return f"{value:.4f}" if kind == "mF1" else f"{100 * value:.2f}"


def per_class_table(result: dict, title: str) -> str:
    """A run's eval result (Evaluator.run plus "step") -> Markdown: summary, then one row per class."""
    subsets = SUBSETS + ((RULE,) if RULE in result else ())
    rule = ("; 'rule' only the cells that the control benchmark's rule decides (docs/control.md; pixel acc "
            "= rule-cell accuracy)") if RULE in result else ""
    lines = [f"# {title}", "",
             f"{result['maps']} maps, step {result['step']}. IoU and Acc in %, F1 as a fraction; means over "
             "the classes present in the split's ground truth; 'unobserved' counts only cells unobserved "
             f"in the input map{rule}. Beyond the paper (docs/training.md): objects through walls = % of the "
             "cells predicted as an object that are structure or void in the truth; ECE = expected "
             "calibration error of the top-1 probability (15 bins), in %.", "",
             "| cells | mIoU | mF1 | mAcc | pixel acc | objects through walls | ECE | counted cells |",
             "|---|---|---|---|---|---|---|---|"]
    for subset in subsets:
        s = result[subset]
        lines.append(f"| {subset} | {fmt(s['mIoU'], 'mIoU')} | {fmt(s['mF1'], 'mF1')} | {fmt(s['mAcc'], 'mAcc')} "
                     f"| {fmt(s['pixel_acc'], 'acc')} | {fmt(s.get('objects_through_walls'), '%')} "
                     f"| {fmt(s.get('ece'), '%')} | {s['cells']} |")
    lines += ["", "| id | class | GT cells | IoU | F1 | Acc | GT cells unobs. | IoU unobs. | F1 unobs. | Acc unobs. |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for c, name in enumerate(NAMES):
        row = [str(result[subset]["support"][c]) if key == "support" else fmt(result[subset][key][c], kind)
               for subset in SUBSETS
               for key, kind in (("support", ""), ("iou", "mIoU"), ("f1", "mF1"), ("acc", "mAcc"))]
        lines.append(f"| {c} | {name} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"
