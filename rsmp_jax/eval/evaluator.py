"""Evaluate a map predictor over a dataset split.

    evaluator = Evaluator(split, model, batch_size=32)
    result = evaluator.run(params, state)   # {"all": scores, "unobserved": scores, "maps": N}

An Evaluator holds the data and one cached jitted function, never parameters. Each batch gives
two (C, C) confusion matrices (rows = truth, columns = argmax of the model's logits): over all
cells, and over the cells unobserved in the input map (`batch["observed"]` False). They are summed
in int64 on the host over the whole split, in order, and scored once (rsmp_jax.eval.metrics). The
last, short batch is padded to the batch size with masked-out maps, so one compilation serves all.
"""

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from rsmp_jax.eval.metrics import confusion_matrix, scores

SUBSETS = ("all", "unobserved")


class Evaluator:
    def __init__(self, split, model, batch_size: int):
        self.split, self.batch_size = split, batch_size
        num_classes = split.map_shape[-1]

        def confusions(params, state, batch, valid):
            logits, _, _ = model.apply(params, state, batch["map"], train=False)
            pred = jnp.argmax(logits, axis=-1)
            cells = jnp.broadcast_to(valid[:, None, None], pred.shape)
            return jnp.stack([confusion_matrix(pred, batch["labels"], cells & mask, num_classes)
                              for mask in (jnp.ones_like(cells), ~batch["observed"])])

        self._confusions = jax.jit(confusions)

    def confusions(self, params, state, *, progress: bool = False) -> np.ndarray:
        """-> (len(SUBSETS), C, C) int64 over the split."""
        total = None
        batches = self.split.batches(self.batch_size, seed=0, epoch=0, shuffle=False, drop_last=False)
        steps = -(-self.split.num_maps // self.batch_size)
        for batch in tqdm(batches, total=steps, disable=not progress, desc="eval", unit="batch"):
            batch, valid = pad_batch(batch, self.batch_size)
            counts = np.asarray(self._confusions(params, state, batch, valid), np.int64)
            total = counts if total is None else total + counts
        return total

    def run(self, params, state, *, progress: bool = False) -> dict:
        counts = self.confusions(params, state, progress=progress)
        return {"maps": self.split.num_maps, **{name: scores(c) for name, c in zip(SUBSETS, counts)}}


def pad_batch(batch: dict, size: int) -> tuple:
    """Pad every array's leading axis to `size` with zeros -> (batch, valid (size,) bool)."""
    n = len(batch["map"])
    padded = {k: np.concatenate([v, np.zeros((size - n,) + v.shape[1:], v.dtype)]) for k, v in batch.items()}
    return padded, np.arange(size) < n
