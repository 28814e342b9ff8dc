"""The semantic relationship loss L_A (Sec. 3.3): binary cross-entropy between sigmoid(A_se) and the
ground-truth relationship map G G^T, over all N^2 node pairs, without forming N x N matrices.

    relation_bce(m, a_obj, labels, block=None, hard=None) -> scalar
    m (B, h, w, C) partial map at the layer's resolution, a_obj (B, C, C), labels (B, h, w) int in [0, C)

With logits l = M A M^T and targets y_ij = [labels_i == labels_j] (= (G G^T)_ij, G one-hot), the
BCE of sigmoid(l) against y is softplus(l) - y l, so the loss is (sum softplus(l) - sum y l) / N^2,
averaged over the batch:
- sum_ij y_ij l_ij = sum_c (M^T g_c)^T A (M^T g_c) = trace(P^T A P), P = M^T G (C x C): closed form.
- sum_ij softplus(l_ij): with hard rows (hard="zero": one-hot or zero, "uniform": one-hot or
  1/C) l_ij = L[t_i, t_j] of the (C + 1) x (C + 1) table between node types
  (`propagate.type_logits`), so the sum is n^T softplus(L) n with n the type counts:
  O(N C + C^2). Otherwise, for N <= DENSE_MAX_NODES the (N x N) logits directly, else
  blocks of `block` query rows (default DEFAULT_BLOCK) under jax.checkpoint, so neither pass keeps
  more than O(N block) numbers.
"""

import jax
import jax.numpy as jnp

from rsmp_jax.graph.propagate import DEFAULT_BLOCK, DENSE_MAX_NODES, type_logits


def _softplus_sum_blocked(q, k, block):
    """sum_ij softplus(q_i . k_j) for one example, over blocks of query rows."""
    n = q.shape[0]
    pad = -n % block
    qb = jnp.pad(q, ((0, pad), (0, 0))).reshape(-1, block, q.shape[1])
    valid = (jnp.arange(n + pad) < n).reshape(-1, block)

    @jax.checkpoint
    def step(total, blk):
        q_i, valid_i = blk
        return total + jnp.sum(jnp.where(valid_i[:, None], jax.nn.softplus(q_i @ k.T), 0.0)), None

    total, _ = jax.lax.scan(step, jnp.zeros((), q.dtype), (qb, valid))
    return total


def _relation_bce_one(m, a_obj, labels, block, hard):
    n, c = m.shape
    g = jax.nn.one_hot(labels, c, dtype=m.dtype)
    p = m.T @ g                                    # (C, C): P[:, c] = sum of m over nodes labelled c
    same_sum = jnp.sum(p * (a_obj @ p))            # trace(P^T A P)
    if hard is not None:
        _, logits, counts = type_logits(m, a_obj, hard)
        softplus_sum = counts @ jax.nn.softplus(logits) @ counts
    elif block is None and n <= DENSE_MAX_NODES:
        softplus_sum = jnp.sum(jax.nn.softplus(m @ a_obj @ m.T))
    else:
        softplus_sum = _softplus_sum_blocked(m @ a_obj, m, block or DEFAULT_BLOCK)
    return (softplus_sum - same_sum) / (n * n)


def relation_bce(m, a_obj, labels, block: int | None = None, hard: str | None = None):
    b, h, w, c = m.shape
    per_example = jax.vmap(lambda mi, ai, li: _relation_bce_one(mi, ai, li, block, hard))(
        m.reshape(b, h * w, c), a_obj, labels.reshape(b, h * w))
    return jnp.mean(per_example)
