"""Feature affinity in Context Prior's form (Yu et al., CVPR 2020, the paper's ref. [36]; beyond the paper:
issue 31, docs/models.md), in low rank and without N x N matrices (N = h w nodes).

Every node gets a code from its own features, so the affinity reaches unobserved nodes too:

    q = LN(X) W_q, k = LN(X) W_k               (B, N, r), r = the number of classes (SeGRM's head size)
    affinity a_ij = sigmoid(q_i . k_j)          supervised against the ideal affinity y_ij = [label_i == label_j]
    propagation softmax_rows(q k^T) . V         in place of softmax_rows(M_p A_obj M_p^T) . V

`affinity_loss(q, k, labels, num_classes)` is Context Prior's affinity loss: the mean BCE over all N^2
pairs plus its global terms, per query row i (over the keys j; Context Prior writes them per column of
its affinity map, which is the same for a symmetric one):
    -log(sum_j a_ij y_ij / sum_j a_ij)  -log(sum_j a_ij y_ij / sum_j y_ij)
    -log(sum_j (1 - a_ij)(1 - y_ij) / sum_j (1 - y_ij))
averaged over the rows (a row whose label fills the map has no negative pairs: its last term is 0).
sum_ij y_ij (q_i . k_j) = sum_c (G^T q)_c . (G^T k)_c in closed form; the softplus sum and the row sums
run over blocks of `block` query rows under jax.checkpoint, so no pass keeps more than O(N block).
`rsmp_jax.graph.dense.affinity_loss_dense` is the N x N formula.
"""

import jax
import jax.numpy as jnp

from rsmp_jax.graph.propagate import DEFAULT_BLOCK
from rsmp_jax.nn import init as initializers
from rsmp_jax.nn.layers import matmul_last

TINY = 1e-12  # keeps the global terms' logarithms finite where an affinity underflows
_code_init = initializers.glorot_uniform()


def affinity_init(key, d: int, r: int) -> dict:
    k_q, k_k = jax.random.split(key)
    return {"wq": _code_init(k_q, (d, r)), "wk": _code_init(k_k, (d, r))}


def affinity_codes(params, x_normed):
    """x_normed (B, h, w, D), the layer-normalised features -> q, k (B, N, r)."""
    b, h, w, _ = x_normed.shape
    flat = lambda wt: matmul_last(x_normed, wt).reshape(b, h * w, -1)
    return flat(params["wq"]), flat(params["wk"])


def _global_terms(rows, same, label_count, n):
    """Context Prior's three global terms per row: rows = sum_j a_ij, same = sum_j a_ij y_ij,
    label_count = sum_j y_ij (N,) -> their mean negative log."""
    negatives = n - label_count
    precision = jnp.log((same + TINY) / (rows + TINY))
    recall = jnp.log((same + TINY) / label_count)
    true_negatives = negatives - rows + same
    # no negative pairs in the row: the term is 0 (the inner where keeps its gradient finite)
    specificity = jnp.log(jnp.where(negatives > 0, (jnp.maximum(true_negatives, 0.0) + TINY) / jnp.maximum(negatives, 1.0),
                                    1.0))
    return -jnp.mean(precision + recall + specificity)


def _affinity_loss_one(q, k, labels, num_classes, block):
    n = q.shape[0]
    g = jax.nn.one_hot(labels, num_classes, dtype=q.dtype)               # (N, C)
    same_logits = jnp.sum((g.T @ q) * (g.T @ k))                         # sum_ij y_ij q_i . k_j
    pad = -n % block
    qb = jnp.pad(q, ((0, pad), (0, 0))).reshape(-1, block, q.shape[1])
    gb = jnp.pad(g, ((0, pad), (0, 0))).reshape(-1, block, num_classes)
    valid = (jnp.arange(n + pad) < n).reshape(-1, block)

    @jax.checkpoint
    def step(softplus_sum, blk):
        q_i, g_i, valid_i = blk
        logits = q_i @ k.T                                                # (block, N)
        a = jax.nn.sigmoid(logits)
        softplus_sum = softplus_sum + jnp.sum(jnp.where(valid_i[:, None], jax.nn.softplus(logits), 0.0))
        return softplus_sum, (jnp.sum(a, -1), jnp.sum((a @ g) * g_i, -1))

    softplus_sum, (rows, same) = jax.lax.scan(step, jnp.zeros((), q.dtype), (qb, gb, valid))
    rows, same = rows.reshape(-1)[:n], same.reshape(-1)[:n]
    unary = (softplus_sum - same_logits) / (n * n)
    return unary + _global_terms(rows, same, g.sum(0)[labels], n)


def affinity_loss(q, k, labels, num_classes: int, block: int | None = None):
    """q, k (B, N, r), labels (B, h, w) int with h w = N -> scalar, the mean over the batch."""
    flat = labels.reshape(labels.shape[0], -1)
    return jnp.mean(jax.vmap(lambda qi, ki, li: _affinity_loss_one(qi, ki, li, num_classes, block or DEFAULT_BLOCK))(
        q, k, flat))
