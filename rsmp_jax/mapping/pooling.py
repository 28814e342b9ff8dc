"""Label pooling: the points of one frame -> a per-cell class distribution (jax, one frame).

`pool_labels(cells, labels, config, num_classes)`:
- cells (N,) int flat cell indices in [0, H*W], H*W = dropped point (see `projection.point_cells`);
- labels (N,) int class ids; ids outside [0, num_classes) are dropped too (inputs are validated
  before they get here; this only keeps the scatter in bounds);
- returns grid (H, W, C) float32: per-cell label frequencies (counts / points in the cell) plus
  `config.epsilon`, normalised to sum to 1; a cell without points is exactly uniform 1/C;
  and seen (H, W) float32, 1.0 where the cell got at least one point.
One scatter-add (segment sum) over `cell * C + label`; no loop over cells or points.
"""

import jax
import jax.numpy as jnp

from rsmp_jax.mapping.config import MapConfig


def pool_labels(cells: jnp.ndarray, labels: jnp.ndarray, config: MapConfig, num_classes: int):
    h, w = config.map_shape
    labels = labels.astype(jnp.int32)
    valid = (cells < h * w) & (labels >= 0) & (labels < num_classes)
    segment = jnp.where(valid, cells * num_classes + labels, h * w * num_classes)
    counts = jax.ops.segment_sum(jnp.ones_like(segment, jnp.float32), segment,
                                 num_segments=h * w * num_classes + 1)[:-1].reshape(h, w, num_classes)
    total = counts.sum(-1, keepdims=True)
    freq = counts / jnp.maximum(total, 1.0) + config.epsilon
    return freq / freq.sum(-1, keepdims=True), (total[..., 0] > 0).astype(jnp.float32)
