"""Evaluate a map predictor over a dataset split.

    evaluator = Evaluator(split, model, batch_size=32)
    result = evaluator.run(params, state)   # {"all": scores, "unobserved": scores, "maps": N}
                                            # (+ "rule": scores on a control dataset)
    Evaluator(split, None, 32, logits=fn).run({}, {})   # any fn(params, state, batch) -> logits (B, H, W, C)

An Evaluator holds the data and one cached jitted function, never parameters. Each batch gives,
over all cells, over the cells unobserved in the input map (`batch["observed"]` False) and, on a
dataset whose manifest states a rule (the relational control benchmark, rsmp_jax.data.control), over
the rule cells (those whose true class is one of the rule's hidden classes: the cells the far key
decides), a (C, C) confusion matrix (rows = truth, columns = argmax of the model's logits) and a (3, 15)
calibration histogram of the top-1 probabilities. They are summed on the host over the whole
split, in order (the counts in int64, the histograms in float64), and scored once
(rsmp_jax.eval.metrics): scores(confusion) plus "objects_through_walls" and "ece". The last, short
batch is padded to the batch size with masked-out maps, so one compilation serves all. A split
with no maps, or a batch whose maps and logits alone would not fit in memory, is a UserError.
"""

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from rsmp_jax.checks import check_memory
from rsmp_jax.errors import UserError
from rsmp_jax.eval.metrics import (calibration_bins, confusion_matrix, expected_calibration_error,
                                   objects_through_walls, scores)

SUBSETS = ("all", "unobserved")
RULE = "rule"  # the third cell set, on datasets with a rule
BATCH_COPIES = 4  # float32 copies of a batch of maps on the device at once: input, padded input, logits, softmax


def rule_classes(manifest: dict, num_classes: int) -> np.ndarray:
    """(C,) bool: the hidden classes of the manifest's rule (all False where it states none)."""
    table = np.zeros(num_classes, bool)
    table[manifest.get("rule", {}).get("hidden_classes", [])] = True
    return table


class Evaluator:
    def __init__(self, split, model, batch_size: int, *, logits=None, where: str = "the split"):
        """logits(params, state, batch) -> (B, H, W, C) logits; default the model's on batch["map"].
        `where` names the split in errors (e.g. "data/maps/cpu/test")."""
        if split.num_maps == 0:
            raise UserError(f"{where}: holds no maps; nothing to evaluate")
        check_memory(BATCH_COPIES * 4 * batch_size * int(np.prod(split.map_shape)), f"eval batch size {batch_size}",
                     f"lower --batch-size ({where} holds {split.num_maps} maps; a batch of them all would be "
                     f"--batch-size {split.num_maps})", on_device=True)
        self.split, self.batch_size = split, batch_size
        num_classes = split.map_shape[-1]
        hidden = rule_classes(split.manifest, num_classes)
        self.subsets = SUBSETS + ((RULE,) if hidden.any() else ())
        if logits is None:
            logits = lambda params, state, batch: model.apply(params, state, batch["map"], train=False)[0]

        def counts(params, state, batch, valid):
            out = logits(params, state, batch)
            pred = jnp.argmax(out, axis=-1)
            cells = jnp.broadcast_to(valid[:, None, None], pred.shape)
            sets = (jnp.ones_like(cells), ~batch["observed"]) + ((jnp.asarray(hidden)[batch["labels"]],)
                                                                 if hidden.any() else ())
            masks = [cells & mask for mask in sets]
            return (jnp.stack([confusion_matrix(pred, batch["labels"], m, num_classes) for m in masks]),
                    jnp.stack([calibration_bins(out, batch["labels"], m) for m in masks]))

        self._counts = jax.jit(counts)

    def counts(self, params, state, *, progress: bool = False) -> tuple:
        """-> (confusions (len(self.subsets), C, C) int64, calibration bins (len(self.subsets), 3, 15)
        float64) over the split."""
        total = None
        batches = self.split.batches(self.batch_size, seed=0, epoch=0, shuffle=False, drop_last=False)
        steps = -(-self.split.num_maps // self.batch_size)
        for batch in tqdm(batches, total=steps, disable=not progress, desc="eval", unit="batch"):
            batch, valid = pad_batch(batch, self.batch_size)
            confusions, bins = self._counts(params, state, batch, valid)
            found = (np.asarray(confusions, np.int64), np.asarray(bins, np.float64))
            total = found if total is None else (total[0] + found[0], total[1] + found[1])
        return total

    def run(self, params, state, *, progress: bool = False) -> dict:
        confusions, bins = self.counts(params, state, progress=progress)
        return {"maps": self.split.num_maps,
                **{name: {**scores(c), "objects_through_walls": objects_through_walls(c),
                          "ece": expected_calibration_error(b)}
                   for name, c, b in zip(self.subsets, confusions, bins)}}


def pad_batch(batch: dict, size: int) -> tuple:
    """Pad every array's leading axis to `size` with zeros -> (batch, valid (size,) bool)."""
    n = len(batch["map"])
    padded = {k: np.concatenate([v, np.zeros((size - n,) + v.shape[1:], v.dtype)]) for k, v in batch.items()}
    return padded, np.arange(size) < n
