"""The relational control benchmark's reference predictors and its steps-to-threshold (docs/control.md).

    logits = rule_logits(rule, num_classes)               # fn(params, state, batch) -> (B, H, W, C): the oracle
    logits = rule_logits(rule, num_classes, guess=c)      # the same without the key: "local-only"
    results = references(root, split)                     # {"oracle", "local_only", "no_prediction"}: eval results
    step = steps_to_threshold(curve, ceiling)             # first curve step whose rule-cell accuracy >= 0.9 ceiling
    text = control_table(references_record, runs_root)    # Markdown: the references and every control run
    control_curves(references_record, runs_root, path)    # PNG: val rule-cell accuracy and train CE against step

The oracle applies the rule: each rule cell (true class a hidden class; rsmp_jax.data.control) gets
table[key], the key read from the input map as the key class that is the argmax of the most observed
cells; every other observed cell gets the input's argmax, every other unobserved cell its true class
(the generator puts only walls, floor, door and void there besides the hidden object). It is told where
the hidden object lies and reads nothing but the key from far away, so its rule-cell scores are the
ceiling of what the rule decides (1.0 when the key is read right in every map). "Local-only" is the
oracle with the key hidden: every rule cell gets one class `guess` (by default the hidden class with
most cells in the train split), the best any predictor can do in expectation without the key (1 /
number of hidden classes, as the key is uniform). No Prediction is the input's argmax everywhere
(rsmp_jax.models.no_prediction). All three are scored by the Evaluator, on the same cell sets as a run.
"""

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.data.dataset import open_split
from rsmp_jax.errors import UserError
from rsmp_jax.eval.evaluator import RULE, SUBSETS, Evaluator, rule_classes
from rsmp_jax.eval.figures import save_curves
from rsmp_jax.eval.report import fmt
from rsmp_jax.eval.tables import collect_runs, curves, mean_std, read_curve
from rsmp_jax.train.rundir import read_log
from rsmp_jax.models import build_model

REFERENCES = {"oracle": "Oracle (the rule: the ceiling)", "local_only": "Local-only (the oracle without the key)",
              "no_prediction": "No Prediction (the input's argmax)"}
COLUMNS = (("all", "mIoU"), ("unobserved", "mIoU"), (RULE, "mIoU"), (RULE, "pixel_acc"))  # control_table's
PROTOCOLS = ("control", "control_5x")  # the control protocols (experiments/map_prediction.py): 1,400 and 7,000 steps
THRESHOLD = 0.9  # steps-to-threshold: the first step at which rule-cell accuracy >= THRESHOLD x the oracle's
# the control table's columns of steps-to-threshold: 0.5 x the oracle is three times what guessing gives
TABLE_THRESHOLDS = (0.5, THRESHOLD)
LAST_POINTS = 10  # the table's steadier summary of a val curve: mean ± std of its last LAST_POINTS points
CONFIDENT = 30.0  # the references' logits: CONFIDENT on the predicted class, 0 elsewhere


def rule_logits(rule: dict, num_classes: int, guess=None):
    """The oracle (guess None) or the local-only reference (every rule cell predicted `guess`) as a
    logits function of the Evaluator: (params, state, batch) -> (B, H, W, C) float32."""
    hidden = jnp.asarray(rule_classes({"rule": rule}, num_classes))
    is_key = np.zeros(num_classes, bool)
    is_key[rule["key_classes"]] = True
    decided = np.zeros(num_classes, np.int32)
    for key, hidden_class in rule["table"]:
        decided[key] = hidden_class

    def logits(params, state, batch):
        del params, state
        seen = jnp.argmax(batch["map"], -1)                                                     # (B, H, W)
        votes = jnp.sum(jax.nn.one_hot(seen, num_classes) * batch["observed"][..., None], axis=(1, 2))
        key = jnp.argmax(jnp.where(jnp.asarray(is_key), votes, -1.0), -1)                       # (B,)
        answer = jnp.asarray(decided)[key] if guess is None else jnp.full_like(key, guess)
        pred = jnp.where(batch["observed"], seen, batch["labels"])
        pred = jnp.where(hidden[batch["labels"]], answer[:, None, None], pred)
        return CONFIDENT * jax.nn.one_hot(pred, num_classes)

    return logits


def references(root, split: str, *, batch_size: int = 32) -> dict:
    """-> {"oracle", "local_only", "no_prediction"}: Evaluator results ("all", "unobserved", "rule")
    on the control dataset at `root`, plus "guess", the local-only reference's class."""
    data = open_split(root, split)
    rule = data.manifest.get("rule")
    if rule is None:
        raise UserError(f"{root}: not a control dataset (its manifest states no rule); build one with "
                        "`rsmp build-dataset --protocol control --out data/maps/control`")
    num_classes = data.map_shape[-1]
    train_cells = np.asarray(data.manifest["splits"]["train"]["stats"]["class_cells"])
    guess = int(rule["hidden_classes"][int(np.argmax(train_cells[rule["hidden_classes"]]))])
    no_prediction = build_model({"name": "no_prediction", "num_classes": num_classes})
    evaluators = {"oracle": Evaluator(data, None, batch_size, logits=rule_logits(rule, num_classes)),
                  "local_only": Evaluator(data, None, batch_size, logits=rule_logits(rule, num_classes, guess)),
                  "no_prediction": Evaluator(data, no_prediction, batch_size)}
    return {"split": split, "guess": guess, **{name: e.run({}, {}) for name, e in evaluators.items()}}


def steps_to_threshold(curve: list, ceiling: float, fraction: float = THRESHOLD, key: str = f"{RULE}_pixel_acc"):
    """The first step of a val curve ([{"step", key, ...}], rsmp_jax.campaign.ablation.curve_point) at
    which `key` reaches fraction x ceiling, or None if it never does."""
    for point in sorted(curve, key=lambda p: p["step"]):
        if point[key] >= fraction * ceiling:
            return point["step"]
    return None


def reference_record(root, splits=("val", "test"), *, batch_size: int = 32) -> dict:
    """{split: {reference: {subset: {"mIoU", "mF1", "mAcc", "pixel_acc", "cells"}}, "guess"}, "data"}: the
    references' scores to commit (experiments/results/control/references.json)."""
    record = {"data": str(root)}
    for split in splits:
        result = references(root, split, batch_size=batch_size)
        record[split] = {"guess": result["guess"],
                         **{name: {subset: {k: result[name][subset][k] for k in ("mIoU", "mF1", "mAcc", "pixel_acc",
                                                                                  "cells")}
                                   for subset in (*SUBSETS, RULE)} for name in REFERENCES}}
    return record


def _step(step) -> str:
    return "never" if step is None else str(step)


def _last_points(curve: list) -> str:
    values = [p[f"{RULE}_pixel_acc"] for p in curve[-LAST_POINTS:]]
    return f"{fmt(values[-1], 'acc')} ({100 * np.mean(values):.2f} ± {100 * np.std(values, ddof=1):.2f})"


def control_table(record: dict, runs_root, protocols=PROTOCOLS) -> str:
    """Markdown: test scores of the references (`reference_record`) and of every evaluated run of
    `protocols` under runs_root, one row per protocol and variant (mean ± std over seeds, n; steps:
    the training steps of the evaluated checkpoints), with each run's steps-to-threshold on its val
    curve against the oracle's val rule-cell accuracy, and its last val point beside the mean ± std of
    its last LAST_POINTS points (a run whose accuracy swings from point to point shows it there)."""
    ceiling = record["val"]["oracle"][RULE]["pixel_acc"]
    steps = " | ".join(f"steps to {f:g} x oracle (val, per seed)" for f in TABLE_THRESHOLDS)
    lines = [f"| row | steps | n | mIoU all | mIoU unobs. | mIoU rule cells | rule-cell acc | {steps} | "
             f"rule-cell acc on val (runs, per seed: last curve point (mean ± std of the last {LAST_POINTS})) |", "|---" * (9 + len(TABLE_THRESHOLDS) - 1) + "|"]
    for name, label in REFERENCES.items():
        scores = record["test"][name]
        lines.append(f"| {label} | - | - | " + " | ".join(fmt(scores[subset][key], key) for subset, key in COLUMNS)
                     + " | -" * len(TABLE_THRESHOLDS) + f" | {fmt(record['val'][name][RULE]['pixel_acc'], 'acc')} |")
    for protocol in protocols:
        for variant, runs in collect_runs(runs_root, protocol).items():
            curves = [curve for curve in (read_curve(run_dir) for run_dir, _, _ in runs)
                      if curve and f"{RULE}_pixel_acc" in curve[-1]]
            reached = [", ".join(_step(steps_to_threshold(curve, ceiling, f)) for curve in curves) or "-"
                       for f in TABLE_THRESHOLDS]
            last = ", ".join(_last_points(curve) for curve in curves) or "-"
            trained = ", ".join(dict.fromkeys(f"{r['step']:,}" if "step" in r else "-" for _, r, _ in runs))
            cells = [mean_std(runs, subset, key) if all(subset in r for _, r, _ in runs) else "-"
                     for subset, key in COLUMNS]
            lines.append(f"| {variant} | {trained} | {len(runs)} | " + " | ".join(cells + reached + [last]) + " |")
    return "\n".join(lines) + "\n"


def control_curves(record: dict, runs_root, path, protocols=PROTOCOLS) -> bool:
    """Draw every control run's val rule-cell accuracy (one line per protocol, variant and seed) and
    its training cross-entropy against step, the oracle and local-only references as levels, to
    `path` (PNG). -> False (nothing drawn) when no run has a curve."""
    val, train = {}, {}
    for protocol in protocols:
        for variant, runs in collect_runs(runs_root, protocol).items():
            for run in runs:
                name = f"{variant} {protocol} s{run[2]}"
                val[name] = curves([run], lambda d: {p["step"]: p[f"{RULE}_pixel_acc"] for p in read_curve(d)
                                                     if f"{RULE}_pixel_acc" in p})
                train[name] = curves([run], lambda d: {r["step"]: r["ce"] for r in read_log(d) if "ce" in r})
    if not any(len(steps) for steps, _ in val.values()):
        return False
    levels = {REFERENCES[name].split(" (")[0]: record["val"][name][RULE]["pixel_acc"] for name in ("oracle", "local_only")}
    save_curves(path, val, train, "Control benchmark: val rule-cell accuracy and training cross-entropy",
                val_label="val rule-cell accuracy (%)", levels=levels)
    return True

