"""Losses of the map predictors.

- pixel_cross_entropy(logits (B,H,W,C), labels (B,H,W) int) -> mean over all cells of
  -log softmax(logits)[label]  (L_M of Eq. 5).
- relationship_enhanced(ce, relation_bce, lam) = lam * ce + (1 - lam) * relation_bce  (Eq. 5).
"""

import jax
import jax.numpy as jnp


def pixel_cross_entropy(logits, labels):
    log_probs = jax.nn.log_softmax(logits.astype(jnp.float32), -1)
    return -jnp.mean(jnp.take_along_axis(log_probs, labels[..., None].astype(jnp.int32), -1))


def relationship_enhanced(ce, relation_bce, lam: float):
    return lam * ce + (1.0 - lam) * relation_bce
