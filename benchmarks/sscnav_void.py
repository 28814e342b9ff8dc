"""What SSCNav's loss leaving out void costs, measured on a trained run's checkpoint (issue 32): where
its predictions of the void cells go, and the mIoU it would get with the void cells predicted void
(an oracle: the most that training on void could give) and with the input kept where observed.

    .venv/bin/python benchmarks/sscnav_void.py --run runs/cpu-sscnav_recipe_zero_init-s0 [--val-maps 256]
        [--out experiments/results/sscnav/void.md]

Scores the first --val-maps maps of the run's val split (in order, batches of 32) with the run's
latest checkpoint and with No Prediction (the argmax of the input map), one confusion matrix each
over all cells and over the unobserved cells, and from them (rsmp_jax.eval.metrics.scores):
- as trained: the run's mIoU;
- void oracle: the void row of the run's confusion moved onto its diagonal (every void cell
  predicted void, every other cell as the run predicts it);
- input kept: No Prediction's confusion over the observed cells plus the run's over the unobserved;
- both: the void oracle applied to the "input kept" confusion.
Read the checkpoint from a copy if the run is still training. Rewrites --out whole.
"""

import argparse
import os
import platform
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import NAMES, VOID
from rsmp_jax.eval.metrics import confusion_matrix, scores
from rsmp_jax.files import write_text
from rsmp_jax.models import build_model
from rsmp_jax.train.loop import load_trained, open_checked_split

EVAL_BATCH = 32
TOP = 6  # classes listed for where the void cells go


def confusions(predict, split, maps: int) -> np.ndarray:
    """-> (2, C, C) int64: the confusion over all cells and over the unobserved cells of the first `maps`."""
    num_classes = split.map_shape[-1]

    def counts(batch, valid):
        pred = predict(batch["map"])
        cells = jnp.broadcast_to(valid[:, None, None], pred.shape)
        return jnp.stack([confusion_matrix(pred, batch["labels"], cells & m, num_classes)
                          for m in (jnp.ones_like(cells), ~batch["observed"])])

    counts = jax.jit(counts)
    total, seen = 0, 0
    for batch in split.batches(EVAL_BATCH, seed=0, epoch=0, shuffle=False, drop_last=False):
        n = len(batch["map"])
        valid = np.arange(n) < min(n, maps - seen)
        total = total + np.asarray(counts(batch, valid), np.int64)
        seen += int(valid.sum())
        if seen >= maps:
            break
    return total


def void_oracle(confusion: np.ndarray) -> np.ndarray:
    """Every void cell (truth void) predicted void, the other rows as they are."""
    out = confusion.copy()
    out[VOID] = 0
    out[VOID, VOID] = confusion[VOID].sum()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, help="a run directory of an SSCNav variant, with its checkpoint")
    parser.add_argument("--val-maps", type=int, default=256)
    parser.add_argument("--out", default="experiments/results/sscnav/void.md")
    args = parser.parse_args()
    config, model, params, state, step = load_trained(args.run)
    val = open_checked_split(config, "val")
    maps = min(args.val_maps, val.num_maps)
    baseline = build_model({"name": "no_prediction", "num_classes": val.map_shape[-1]})
    run = confusions(lambda m: jnp.argmax(model.apply(params, state, m, train=False)[0], -1), val, maps)
    none = confusions(lambda m: jnp.argmax(baseline.apply({}, {}, m, train=False)[0], -1), val, maps)
    kept = (none[0] - none[1]) + run[1]  # observed cells from the input, the rest the run's
    rows = [("No Prediction", none[0], none[1]), ("as trained", run[0], run[1]),
            ("void oracle", void_oracle(run[0]), void_oracle(run[1])), ("input kept", kept, run[1]),
            ("input kept + void oracle", void_oracle(kept), void_oracle(run[1]))]
    void_row = run[0][VOID] / max(run[0][VOID].sum(), 1)
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
               f"{os.getloadavg()[0]:.1f} at the end, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    lines = ["# What SSCNav's loss leaving out void costs (issue 32)", "",
             f"Command: `benchmarks/sscnav_void.py --run {args.run} --val-maps {args.val_maps}`  ",
             f"Run: {config['name']} (seed {config['train']['seed']}), checkpoint at step {step}; "
             f"the first {maps} val maps.  ", f"Machine: {machine}", "",
             f"Void cells: {100 * none[0][VOID].sum() / none[0].sum():.1f} % of the cells, "
             f"{100 * none[1][VOID].sum() / max(none[0][VOID].sum(), 1):.2f} % of them unobserved. "
             "The run predicts them as: " + ", ".join(
                 f"{NAMES[c]} {100 * void_row[c]:.1f} %" for c in np.argsort(-void_row)[:TOP] if void_row[c] > 0) + ".",
             "", "| prediction | mIoU all | mIoU unobserved | void IoU | free_space IoU |", "|---|---:|---:|---:|---:|"]
    free = NAMES.index("free_space")
    for name, everywhere, unobserved in rows:
        s, u = scores(everywhere), scores(unobserved)
        lines.append(f"| {name} | {100 * s['mIoU']:.2f} | {100 * u['mIoU']:.2f} | {s['iou'][VOID]:.3f} | "
                     f"{s['iou'][free]:.3f} |")
    write_text(Path(args.out), "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
