"""Losses of the map predictors.

- pixel_cross_entropy(logits (B,H,W,C), labels (B,H,W) int) -> mean over all cells of
  -log softmax(logits)[label]  (L_M of Eq. 5), computed as logsumexp(logits) - logits[label]: the
  (B,H,W,C) log-probabilities are never formed: 1.41x faster value and gradient than
  take_along_axis of log_softmax at 8x64x64x27 (one thread, benchmarks/bench_alternatives.py).
- relationship_enhanced(ce, relation_bce, lam) = lam * ce + (1 - lam) * relation_bce  (Eq. 5).
"""

import jax
import jax.numpy as jnp


def pixel_cross_entropy(logits, labels):
    logits = logits.astype(jnp.float32)
    picked = jnp.take_along_axis(logits, labels[..., None].astype(jnp.int32), -1)[..., 0]
    return jnp.mean(jax.nn.logsumexp(logits, -1) - picked)


def relationship_enhanced(ce, relation_bce, lam: float):
    """lam * ce + (1 - lam) * relation_bce; any relationship loss in the second place (the affinity's too)."""
    return lam * ce + (1.0 - lam) * relation_bce
