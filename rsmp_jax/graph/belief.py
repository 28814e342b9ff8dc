"""M_p from the network's own class belief, so that unobserved nodes get rows of their own (beyond the
paper: issue 31, docs/models.md "Relationships that reach the unobserved cells").

With M_p pooled from the input map, every unobserved node has the same row, so SeGRM sends all of them
one message and L_A never touches them (`rsmp_jax.eval.relation_audit`). Here a small class head on the
block's features X (B, h, w, D) predicts each node's class, and M_p keeps the input's one-hot row where
a node was observed and takes the belief's row elsewhere:

    M_p = M_in + (1 - observed) * rows(belief),   M_in the `majority`-pooled input (one-hot or zero)

Sources (the `m_p` key of a model config; SOURCES maps each to (rows, gradient)):
- "input": today's M_p, the pooled input alone (no head).
- "belief_hard": rows = one_hot(argmax belief). Every row is one-hot, so SeGRM and L_A keep the exact
  class-pooled paths (hard="zero") at M0-like cost; the head learns only from its own cross-entropy.
- "belief_soft": rows = softmax(belief); gradients of SeGRM and L_A reach the head (dense / blocked
  paths, O(N^2 (C + D))).
- "belief_soft_stop": the same rows under stop_gradient: the head learns only from its cross-entropy.

    params = class_head_init(key, d, c)     {"w" (D, C), "b" (C,)}
    logits = class_head(params, x)          (B, h, w, C)
    m_p = belief_map(m_in, logits, source)  (B, h, w, C)
"""

import math

import jax
import jax.numpy as jnp

from rsmp_jax.nn import init as initializers
from rsmp_jax.nn.layers import matmul_last

SOURCES = {"input": None, "belief_hard": ("hard", False), "belief_soft": ("soft", True),
           "belief_soft_stop": ("soft", False)}


def class_head_init(key, d: int, c: int) -> dict:
    """A 1x1 class head D -> C (PyTorch's default Linear init)."""
    k_w, k_b = jax.random.split(key)
    bound = 1.0 / math.sqrt(d)
    return {"w": initializers.he_uniform(math.sqrt(5.0))(k_w, (d, c)),
            "b": jax.random.uniform(k_b, (c,), minval=-bound, maxval=bound)}


def class_head(params, x):
    """x (B, h, w, D) -> class logits (B, h, w, C)."""
    return matmul_last(x, params["w"]) + params["b"]


def graph_rows(source: str) -> str | None:
    """The `hard` argument of the graph paths for M_p of this source with `majority` pooling."""
    return None if SOURCES[source] is not None and SOURCES[source][0] == "soft" else "zero"


def belief_map(m_in, logits, source: str):
    """m_in (B, h, w, C) one-hot or zero rows, logits (B, h, w, C) -> M_p with the belief where m_in is zero."""
    rows, gradient = SOURCES[source]
    if rows == "hard":
        belief = jax.nn.one_hot(jnp.argmax(logits, -1), logits.shape[-1], dtype=m_in.dtype)
    else:
        belief = jax.nn.softmax(logits, -1)
        belief = belief if gradient else jax.lax.stop_gradient(belief)
    unobserved = 1.0 - jnp.sum(m_in, -1, keepdims=True)
    return m_in + unobserved * belief
