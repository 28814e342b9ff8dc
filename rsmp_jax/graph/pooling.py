"""The input partial map M_p and ground-truth labels brought to a layer's resolution.

    pool_map(maps, (h, w), mode) -> (B, h, w, C)       maps (B, H, W, C) probabilities, H % h == W % w == 0
    pool_labels(labels, (h, w), num_classes) -> (B, h, w) int32

Modes (the `pooling` key of a model config; "majority" is the default, see docs/models.md):
- "majority": hard M_p. Each fine cell votes for its most probable class if it was observed (its
  distribution is not uniform: max - min > OBSERVED_MARGIN); a coarse cell is the one-hot of the
  class with the most votes (ties to the lower id), or a zero row if no fine cell under it was
  observed. Rows are one-hot or zero, so the graph layers take their exact class-pooled paths.
- "average": soft M_p, the mean of the fine distributions (rows stay on the simplex; unobserved
  cells stay uniform).
Both are constants of the input (no gradient flows into the map).
"""

import jax
import jax.numpy as jnp

OBSERVED_MARGIN = 1e-4
MODES = ("majority", "average")


def _window_sum(x, out_hw):
    b, h, w, c = x.shape
    fh, fw = h // out_hw[0], w // out_hw[1]
    if fh * out_hw[0] != h or fw * out_hw[1] != w:
        raise ValueError(f"pooling: {h}x{w} does not divide into {out_hw[0]}x{out_hw[1]}")
    return x.reshape(b, out_hw[0], fh, out_hw[1], fw, c).sum((2, 4))


def _majority(votes, out_hw):
    """votes (B, H, W, C) one-hot or zero rows -> (B, h, w, C) one-hot of the winner, or zero."""
    counts = _window_sum(votes, out_hw)
    winner = jax.nn.one_hot(jnp.argmax(counts, -1), counts.shape[-1], dtype=votes.dtype)
    return winner * (jnp.max(counts, -1, keepdims=True) > 0)


def pool_map(maps, out_hw, mode: str = "majority"):
    maps = jax.lax.stop_gradient(maps)
    if mode == "average":
        fh, fw = maps.shape[1] // out_hw[0], maps.shape[2] // out_hw[1]
        return _window_sum(maps, out_hw) / (fh * fw)
    if mode != "majority":
        raise ValueError(f"pooling mode {mode!r}: expected one of {MODES}")
    observed = (jnp.max(maps, -1, keepdims=True) - jnp.min(maps, -1, keepdims=True)) > OBSERVED_MARGIN
    votes = jax.nn.one_hot(jnp.argmax(maps, -1), maps.shape[-1], dtype=maps.dtype) * observed
    return _majority(votes, out_hw)


def pool_labels(labels, out_hw, num_classes: int):
    """Majority label of each coarse cell (ties to the lower id); the identity at full resolution."""
    if labels.shape[1:3] == tuple(out_hw):
        return labels.astype(jnp.int32)
    votes = jax.nn.one_hot(labels, num_classes, dtype=jnp.float32)
    return jnp.argmax(_window_sum(votes, out_hw), -1).astype(jnp.int32)
