"""Bilinear resizing of NHWC feature maps with align_corners=True semantics (PyTorch's
`nn.Upsample(mode="bilinear", align_corners=True)`, used by L2M's ResNetUNet).

Output pixel i of an axis of n_out samples the input at u = i (n_in - 1) / (n_out - 1) (u = 0 when
n_out == 1): the corner pixels of input and output coincide. Each axis is a small (n_out x n_in)
interpolation matrix, so resizing is two matrix products (exact, differentiable, no gathers):
`separable_matmul`, which `rsmp_jax.graph.propagate.spatial_propagate` shares.
"""

import jax.numpy as jnp
import numpy as np


def separable_matmul(rows, cols, x):
    """out[b, i, j] = sum_{a, c} rows[i, a] cols[j, c] x[b, a, c]; rows (H, h), cols (W, w), x (B, h, w, C).

    Rows first, as one (H x h) @ (h x w C) product per map (no transpose), then the columns. Measured
    against one three-operand einsum, side by side: 1.7x for spatial_propagate at 64x64x64 (load ~8),
    1.5x fwd + bwd for the UNet's x2 upsampling at 8x32x32x32 and 8x32x32x128 (load ~11)."""
    b, h, w, c = x.shape
    mixed = jnp.matmul(rows, x.reshape(b, h, w * c)).reshape(b, rows.shape[0], w, c)
    return jnp.einsum("jc,bick->bijk", cols, mixed)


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
