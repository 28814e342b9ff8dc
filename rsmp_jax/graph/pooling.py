"""The input partial map M_p and ground-truth labels brought to a layer's resolution.

    pool_map(maps, (h, w), mode) -> (B, h, w, C)       maps (B, H, W, C) probabilities, H % h == W % w == 0
    pool_labels(labels, (h, w), num_classes) -> (B, h, w) int32

Modes (the `pooling` key of a model config; "majority" is the default, see docs/models.md):
- "majority": hard M_p. Each fine cell votes for its most probable class if it was observed (its
  distribution is not uniform: max - min > OBSERVED_MARGIN); a coarse cell is the one-hot of the
  class with the most votes (ties to the lower id), or a zero row if no fine cell under it was
  observed.
- "majority_uniform": the same votes, but a coarse cell with nothing observed is the uniform row
  1/C (what the released code's softmax makes of an unobserved, uniform cell), so every pair of
  nodes has a logit that depends on A_obj.
- "average": soft M_p, the mean of the fine distributions (unobserved cells stay uniform).
- "soft_max": the RSMPNet authors' M_p (jws39/semantic-map-prediction, resnetUnet.py AE.forward):
  softmax over the classes of the input map (our input is probabilities, as theirs is: a one-hot
  cell becomes (e, 1, ..., 1) / (e + C - 1), a uniform cell stays uniform), then a per-class max
  pool over each coarse cell's window, so every class observed under it stays present. Rows are
  not normalised.
Every mode is a constant of the input (no gradient flows into the map). HARD_ROWS says which
modes give rows that the graph layers' exact class-pooled paths accept (`hard` of
`rsmp_jax.graph.propagate.semantic_propagate` and `relation.relation_bce`): one-hot or zero rows
("zero"), one-hot or uniform rows ("uniform"), or anything (None: the dense / blocked paths).
"""

import jax
import jax.numpy as jnp

OBSERVED_MARGIN = 1e-4
HARD_ROWS = {"majority": "zero", "majority_uniform": "uniform", "average": None, "soft_max": None}
MODES = tuple(HARD_ROWS)


def _windows(x, out_hw):
    """(B, H, W, C) -> (B, h, H / h, w, W / w, C): the fine cells under each coarse cell."""
    b, h, w, c = x.shape
    fh, fw = h // out_hw[0], w // out_hw[1]
    if fh * out_hw[0] != h or fw * out_hw[1] != w:
        raise ValueError(f"pooling: {h}x{w} does not divide into {out_hw[0]}x{out_hw[1]}")
    return x.reshape(b, out_hw[0], fh, out_hw[1], fw, c)


def _majority(maps, out_hw):
    """Observed cells vote for their argmax -> (B, h, w, C) one-hot of the winner, or zero."""
    observed = (jnp.max(maps, -1, keepdims=True) - jnp.min(maps, -1, keepdims=True)) > OBSERVED_MARGIN
    votes = jax.nn.one_hot(jnp.argmax(maps, -1), maps.shape[-1], dtype=maps.dtype) * observed
    counts = _windows(votes, out_hw).sum((2, 4))
    winner = jax.nn.one_hot(jnp.argmax(counts, -1), counts.shape[-1], dtype=votes.dtype)
    return winner * (jnp.max(counts, -1, keepdims=True) > 0)


def _majority_uniform(maps, out_hw):
    hard = _majority(maps, out_hw)
    return hard + (1.0 - jnp.sum(hard, -1, keepdims=True)) / maps.shape[-1]


def _average(maps, out_hw):
    return _windows(maps, out_hw).mean((2, 4))


def _soft_max(maps, out_hw):
    return _windows(jax.nn.softmax(maps, -1), out_hw).max((2, 4))


_POOL = {"majority": _majority, "majority_uniform": _majority_uniform, "average": _average,
         "soft_max": _soft_max}


def pool_map(maps, out_hw, mode: str = "majority"):
    if mode not in _POOL:
        raise ValueError(f"pooling mode {mode!r}: expected one of {MODES}")
    return _POOL[mode](jax.lax.stop_gradient(maps), tuple(out_hw))


def pool_labels(labels, out_hw, num_classes: int):
    """Majority label of each coarse cell (ties to the lower id); the identity at full resolution."""
    if labels.shape[1:3] == tuple(out_hw):
        return labels.astype(jnp.int32)
    votes = jax.nn.one_hot(labels, num_classes, dtype=jnp.float32)
    return jnp.argmax(_windows(votes, out_hw).sum((2, 4)), -1).astype(jnp.int32)
