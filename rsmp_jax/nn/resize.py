"""Bilinear resizing of NHWC feature maps with align_corners=True semantics (PyTorch's
`nn.Upsample(mode="bilinear", align_corners=True)`, used by L2M's ResNetUNet).

Output pixel i of an axis of n_out samples the input at u = i (n_in - 1) / (n_out - 1) (u = 0 when
n_out == 1): the corner pixels of input and output coincide. Each axis is a small (n_out x n_in)
interpolation matrix, so resizing is two matrix products (exact, differentiable, no gathers):
`separable_matmul`, which `rsmp_jax.graph.propagate.spatial_propagate` shares.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax


def _rows_product(rows, x):
    """out[b, i, j, c] = sum_a rows[i, a] x[b, a, j, c]; rows (H, h), x (B, h, w, C) -> (B, H, w, C).

    One (H x h) @ (h x w C) product per map as a batched dot_general: a broadcast lhs (jnp.matmul)
    makes XLA's CPU backend transpose x and the result around one large matmul instead."""
    b, h, w, c = x.shape
    out = lax.dot_general(jnp.broadcast_to(rows, (b, *rows.shape)), x.reshape(b, h, w * c),
                          (((2,), (1,)), ((0,), (0,))))
    return out.reshape(b, rows.shape[0], w, c)


def _cols_product(cols, x):
    """out[b, i, j, c] = sum_d cols[j, d] x[b, i, d, c]; cols (W, w), x (B, h, w, C) -> (B, h, W, C).

    Written as a broadcast product and a sum over d, which XLA's CPU backend runs as one fused
    kernel in x's layout; an einsum here becomes transpose, matmul, transpose."""
    return jnp.sum(cols[:, :, None] * x[:, :, None], axis=3)


@jax.custom_vjp
def separable_matmul(rows, cols, x):
    """out[b, i, j] = sum_{a, c} rows[i, a] cols[j, c] x[b, a, c]; rows (H, h), cols (W, w), x (B, h, w, C).

    Rows first (`_rows_product`), then the columns (`_cols_product`), with no transposes of x. The
    custom VJP applies the same two forms with the transposed matrices (the automatic transpose of
    `_cols_product`'s sum is a slow reduction); the matrices get their exact cotangents too.
    Measured against the previous form (jnp.matmul rows, einsum columns), side by side in CPU time
    (load ~9): fwd+bwd 1.6x for spatial_propagate at 8x64x64x64, 1.7x-2.3x for the x2 upsampling at
    8x32x32x32 and 8x32x32x128; 0.85x only at 8x32x32x4 (0.1 ms)."""
    return _cols_product(cols, _rows_product(rows, x))


def _separable_fwd(rows, cols, x):
    mixed = _rows_product(rows, x)
    return _cols_product(cols, mixed), (rows, cols, x, mixed)


def _separable_bwd(residuals, g):
    rows, cols, x, mixed = residuals
    g_mixed = _cols_product(cols.T, g)                       # (B, H, w, C)
    return (jnp.einsum("biwc,bawc->ia", g_mixed, x), jnp.einsum("bijc,bidc->jd", g, mixed),
            _rows_product(rows.T, g_mixed))


separable_matmul.defvjp(_separable_fwd, _separable_bwd)


def interpolation_matrix(n_out: int, n_in: int) -> np.ndarray:
    """(n_out, n_in) float32 matrix R with R @ signal = align_corners linear resampling."""
    if n_out < 1 or n_in < 1:
        raise ValueError(f"resize: sizes must be positive, got n_out={n_out}, n_in={n_in}")
    u = np.arange(n_out) * ((n_in - 1) / (n_out - 1)) if n_out > 1 else np.zeros(1)
    low = np.clip(np.floor(u).astype(int), 0, n_in - 1)
    high = np.minimum(low + 1, n_in - 1)
    frac = u - low
    matrix = np.zeros((n_out, n_in), np.float64)
    np.add.at(matrix, (np.arange(n_out), low), 1.0 - frac)
    np.add.at(matrix, (np.arange(n_out), high), frac)
    return matrix.astype(np.float32)


def resize_bilinear(x, out_hw):
    """(B, h, w, C) -> (B, H, W, C), align_corners=True."""
    rows = jnp.asarray(interpolation_matrix(out_hw[0], x.shape[1]), x.dtype)
    cols = jnp.asarray(interpolation_matrix(out_hw[1], x.shape[2]), x.dtype)
    return separable_matmul(rows, cols, x)
