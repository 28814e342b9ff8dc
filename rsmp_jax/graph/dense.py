"""The dense N x N formulas of the graph layers (N = h w nodes): the slow, obvious references that
tests and benchmarks compare the fast paths of `propagate` and `relation` against. They form every
adjacency matrix explicitly, so they are only for small maps. Shapes as in those modules.
"""

import jax
import jax.numpy as jnp


def manhattan_adjacency(h: int, w: int, temperature: float = 1.0):
    """(N, N) A_sp = -(|y_i - y_j| + |x_i - x_j|) / T over the row-major nodes of an h x w map."""
    yy, xx = jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij")
    y, x = yy.reshape(-1).astype(jnp.float32), xx.reshape(-1).astype(jnp.float32)
    return -(jnp.abs(y[:, None] - y[None, :]) + jnp.abs(x[:, None] - x[None, :])) / temperature


def spatial_propagate_dense(v, temperature: float = 1.0):
    b, h, w, d = v.shape
    weights = jax.nn.softmax(manhattan_adjacency(h, w, temperature), axis=-1)
    return jnp.einsum("ij,bjd->bid", weights, v.reshape(b, h * w, d)).reshape(v.shape)


def semantic_adjacency(m, a_obj):
    """(B, N, N) A_se = M A_obj M^T."""
    b, h, w, c = m.shape
    flat = m.reshape(b, h * w, c)
    return flat @ a_obj @ jnp.swapaxes(flat, 1, 2)


def semantic_propagate_dense(m, a_obj, v):
    b, h, w, d = v.shape
    weights = jax.nn.softmax(semantic_adjacency(m, a_obj), axis=-1)
    return (weights @ v.reshape(b, h * w, d)).reshape(v.shape)


def relation_bce_dense(m, a_obj, labels):
    """Mean over batch and all N^2 pairs of BCE(sigmoid(A_se), [labels_i == labels_j])."""
    logits = semantic_adjacency(m, a_obj)
    flat = labels.reshape(labels.shape[0], -1)
    same = (flat[:, :, None] == flat[:, None, :]).astype(logits.dtype)
    return jnp.mean(jax.nn.softplus(logits) - same * logits)


def affinity_loss_dense(q, k, labels, num_classes: int):
    """Context Prior's affinity loss with the (B, N, N) affinity a = sigmoid(q k^T) formed: mean BCE over
    all pairs, plus per row the mean of -log(TP / sum a), -log(TP / sum y), -log(TN / sum (1 - y))."""
    flat = labels.reshape(labels.shape[0], -1)
    logits = q @ jnp.swapaxes(k, 1, 2)
    y = (flat[:, :, None] == flat[:, None, :]).astype(q.dtype)
    a = jax.nn.sigmoid(logits)
    bce = -(y * jnp.log(a) + (1 - y) * jnp.log(1 - a))
    tp, tn = jnp.sum(a * y, -1), jnp.sum((1 - a) * (1 - y), -1)
    negatives = jnp.sum(1 - y, -1)
    spec = jnp.log(jnp.where(negatives > 0, tn / jnp.maximum(negatives, 1.0), 1.0))   # no negatives: 0
    glob = -jnp.mean(jnp.log(tp / a.sum(-1)) + jnp.log(tp / y.sum(-1)) + spec, -1)
    return jnp.mean(jnp.mean(bce, (1, 2)) + glob)
