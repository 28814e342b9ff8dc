"""Graph propagation over the h x w pixel nodes of a feature map, without N x N matrices (N = h w).

Both functions compute softmax_rows(A) . V for one adjacency A (N x N) over the nodes of a map,
batched over the leading axis; layouts are NHWC, v is (B, h, w, D) and the result has v's shape.

spatial_propagate(v, temperature=1.0)
    A_sp(i, j) = -manhattan(i, j) / temperature (SpGRM, Eq. 4). exp(-(|dy| + |dx|) / T) is a product,
    so the row softmax is K_h (h x h) times K_w (w x w), each row-normalised:
    out[a, c] = sum_{b, d} K_h[a, b] K_w[c, d] v[b, d]: two small matrix products, O(N (h + w) D).

semantic_propagate(m, a_obj, v, block=None, hard=None)
    A_se = M A_obj M^T (SeGRM, Eq. 3), m (B, h, w, C) the partial map at this resolution,
    a_obj (B, C, C). softmax_rows(A_se) . V is attention with queries M A_obj, keys M, head size C
    and scale 1. Paths, all exact (float32 rounding):
    - hard="zero" (every row of m one-hot or zero, majority-pooled maps) or hard="uniform" (every
      row one-hot or the uniform row 1/C): rows take at most C + 1 values, so queries and keys
      have C + 1 types (class c, or "other" with row z = 0 or 1/C) and the logit of a pair is
      L[t_i, t_j] of a (C + 1) x (C + 1) table (`type_logits`: A_obj, A z, z^T A, z^T A z).
      With S_t the feature sum and n_t the count of the nodes of type t, a node of type q gets
      sum_t e^{L[q, t]} S_t / sum_t n_t e^{L[q, t]}: a (C + 1)-row table gathered by type,
      O(N C D), no blocks.
    - block=None and N <= DENSE_MAX_NODES: the N x N logits are small, so one fused dense
      computation: on GPU/TPU jax.nn.dot_product_attention (C and D zero-padded to one multiple of
      8, scale 1); on CPU plain softmax(q k^T) v, which benchmarks/bench_graph.py measures faster
      there than dot_product_attention (whose padding of C to D's width triples the logit work).
    - otherwise: online softmax over key blocks of `block` nodes (default DEFAULT_BLOCK), memory
      O(B N block) forwards and backwards: the gradient is the flash-attention backward pass
      (a custom VJP that recomputes each block's probabilities from the saved log-sum-exp).
"""

import functools

import jax
import jax.numpy as jnp

from rsmp_jax.nn.resize import separable_matmul

DENSE_MAX_NODES = 1024
DEFAULT_BLOCK = 256
HARD = ("zero", "uniform")


def _manhattan_kernel(n: int, temperature: float):
    """(n, n) row-normalised exp(-|a - b| / T)."""
    idx = jnp.arange(n, dtype=jnp.float32)
    logits = -jnp.abs(idx[:, None] - idx[None, :]) / temperature
    return jax.nn.softmax(logits, axis=-1)


def spatial_propagate(v, temperature: float = 1.0):
    """softmax_rows(-manhattan / T) . v for v (B, h, w, D); exact, separable (rsmp_jax.nn.resize's
    separable_matmul: rows first, then columns)."""
    return separable_matmul(_manhattan_kernel(v.shape[1], temperature), _manhattan_kernel(v.shape[2], temperature), v)


def type_logits(m, a_obj, hard: str):
    """Node types of one example whose rows are one-hot, or else zero (hard="zero") or uniform
    (hard="uniform"): m (N, C), a_obj (C, C) -> (classes (N, C) one-hot or zero rows, logits
    (C + 1, C + 1) between types, counts (C + 1,) nodes per type); type C is "other"."""
    if hard not in HARD:
        raise ValueError(f"hard rows {hard!r}: expected one of {HARD}")
    c = m.shape[1]
    classes = m if hard == "zero" else (m > 0.5 * (1.0 + 1.0 / c)).astype(m.dtype)
    other = jnp.full((c,), 0.0 if hard == "zero" else 1.0 / c, m.dtype)   # the row z of type C
    prototypes = jnp.concatenate([jnp.eye(c, dtype=m.dtype), other[None]])  # (C + 1, C)
    logits = prototypes @ a_obj @ prototypes.T
    per_class = jnp.sum(classes, 0)
    counts = jnp.concatenate([per_class, (m.shape[0] - jnp.sum(per_class))[None]])
    return classes, logits, counts


def _class_pooled(m, a_obj, v, hard):
    """Exact softmax(M A M^T) V for one example with hard rows; m (N, C), a_obj (C, C), v (N, D) -> (N, D).

    A node's logits depend only on its own type and the keys' types, so the result is a
    (C + 1)-row table gathered by type: O(C^2 D) for the table, O(N C D) for the sums and the gather.
    """
    classes, logits, counts = type_logits(m, a_obj, hard)
    class_sums = classes.T @ v                                          # (C, D) feature sum per class
    sums = jnp.concatenate([class_sums, (jnp.sum(v, 0) - jnp.sum(class_sums, 0))[None]])   # (C + 1, D)
    present = counts > 0
    # per query type, the largest logit some key attains; absent types weigh 0
    shift = jnp.max(jnp.where(present, logits, -jnp.inf), -1, keepdims=True)
    weights = jnp.exp(jnp.where(present, logits - shift, -jnp.inf))      # (C + 1, C + 1)
    table = (weights @ sums) / (weights @ counts[:, None])
    return classes @ table[:-1] + (1.0 - jnp.sum(classes, -1, keepdims=True)) * table[-1]


def _dense_attention(q, k, v):
    """Batched exact attention softmax(q k^T) v with the N x N logits; q, k (B, N, C), v (B, N, D)."""
    if jax.default_backend() == "cpu":
        return jax.nn.softmax(q @ jnp.swapaxes(k, 1, 2), axis=-1) @ v
    return fused_attention(q, k, v)


def fused_attention(q, k, v):
    """The same through jax.nn.dot_product_attention; q, k (B, N, C), v (B, N, D).

    It wants one head size for queries, keys and values: all are zero-padded to a multiple of 8
    that holds both C and D (zero columns change neither q . k nor the kept output columns).
    """
    size = -(-max(q.shape[-1], v.shape[-1]) // 8) * 8
    pad = lambda a: jnp.pad(a, ((0, 0), (0, 0), (0, size - a.shape[-1])))[:, :, None]
    out = jax.nn.dot_product_attention(pad(q), pad(k), pad(v), scale=1.0)
    return out[:, :, 0, :v.shape[-1]]


def _key_blocks(k, v, block):
    """Pad keys to a multiple of `block` and split: (nb, block, C), (nb, block, D), valid (nb, block)."""
    n = k.shape[0]
    pad = -n % block
    valid = jnp.arange(n + pad) < n
    split = lambda a: jnp.pad(a, ((0, pad), (0, 0))).reshape(-1, block, a.shape[-1])
    return split(k), split(v), valid.reshape(-1, block)


def _flash_forward(q, k, v, block):
    kb, vb, valid = _key_blocks(k, v, block)

    def step(carry, blk):
        run_max, run_sum, acc = carry
        k_j, v_j, valid_j = blk
        s = jnp.where(valid_j, q @ k_j.T, -jnp.inf)           # (N, block)
        new_max = jnp.maximum(run_max, jnp.max(s, -1))
        p = jnp.exp(s - new_max[:, None])
        rescale = jnp.exp(run_max - new_max)
        return (new_max, run_sum * rescale + jnp.sum(p, -1), acc * rescale[:, None] + p @ v_j), None

    n = q.shape[0]
    init = (jnp.full((n,), -jnp.inf, q.dtype), jnp.zeros((n,), q.dtype), jnp.zeros((n, v.shape[1]), v.dtype))
    (run_max, run_sum, acc), _ = jax.lax.scan(step, init, (kb, vb, valid))
    return acc / run_sum[:, None], run_max + jnp.log(run_sum)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3,))
def _flash_attention(q, k, v, block):
    """softmax(q k^T) v for one example by online softmax over key blocks; q, k (N, C), v (N, D)."""
    return _flash_forward(q, k, v, block)[0]


def _flash_fwd(q, k, v, block):
    out, lse = _flash_forward(q, k, v, block)
    return out, (q, k, v, out, lse)


def _flash_bwd(block, residuals, d_out):
    q, k, v, out, lse = residuals
    kb, vb, valid = _key_blocks(k, v, block)
    delta = jnp.sum(d_out * out, -1, keepdims=True)           # (N, 1) = rowsum(dP * P)

    def step(d_q, blk):
        k_j, v_j, valid_j = blk
        p = jnp.where(valid_j, jnp.exp(q @ k_j.T - lse[:, None]), 0.0)   # (N, block) probabilities
        d_s = p * (d_out @ v_j.T - delta)
        return d_q + d_s @ k_j, (d_s.T @ q, p.T @ d_out)

    d_q, (d_k, d_v) = jax.lax.scan(step, jnp.zeros_like(q), (kb, vb, valid))
    n = k.shape[0]
    return d_q, d_k.reshape(-1, k.shape[1])[:n], d_v.reshape(-1, v.shape[1])[:n]


_flash_attention.defvjp(_flash_fwd, _flash_bwd)


def semantic_propagate(m, a_obj, v, block: int | None = None, hard: str | None = None):
    """softmax_rows(M A_obj M^T) . V; m (B, h, w, C), a_obj (B, C, C), v (B, h, w, D) -> (B, h, w, D)."""
    b, h, w, c = m.shape
    keys = m.reshape(b, h * w, c)
    values = v.reshape(b, h * w, v.shape[-1])
    if hard is not None:
        out = jax.vmap(lambda k, a, x: _class_pooled(k, a, x, hard))(keys, a_obj, values)
    else:
        out = attention(keys @ a_obj, keys, values, block)
    return out.reshape(v.shape)


def attention(q, k, v, block: int | None = None):
    """Exact softmax(q k^T) v, scale 1, without the N x N logits unless N <= DENSE_MAX_NODES and block is
    None; q, k (B, N, r), v (B, N, D) -> (B, N, D). SeGRM's soft rows and the feature affinity use it."""
    if block is None and q.shape[1] <= DENSE_MAX_NODES:
        return _dense_attention(q, k, v)
    return jax.vmap(lambda qi, ki, vi: _flash_attention(qi, ki, vi, block or DEFAULT_BLOCK))(q, k, v)
