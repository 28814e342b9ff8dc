"""Geodesic distances on a 2D grid: Dijkstra over the 8-connected free cells (scipy.sparse.csgraph).

`distance_field(free, sources, cell_m)`: free (H, W) bool, sources (H, W) bool -> (H, W) float64
metres from the nearest source along 8-connected moves through free cells (a straight step costs
cell_m, a diagonal sqrt(2) cell_m; a diagonal needs both side cells free, so paths never cut a
corner); inf where no source is reachable. Sources that are not free count as free.
`path_from(predecessors, cell)`: the cells from the field's source to `cell` (row, col), for a field
made by `distance_field(..., with_predecessors=True)` from a single source.
"""

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

_MOVES = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, np.sqrt(2.0)), (1, -1, np.sqrt(2.0)))


def grid_graph(free: np.ndarray, cell_m: float) -> csr_matrix:
    """Symmetric sparse graph over the H * W cells (flat index r * W + c) joining free neighbours."""
    h, w = free.shape
    index = np.arange(h * w).reshape(h, w)
    rows, cols, weights = [], [], []
    for dr, dc, length in _MOVES:
        a = free[:h - dr, max(0, -dc):w - max(0, dc)]
        b = free[dr:, max(0, dc):w + min(0, dc)]
        ok = a & b
        if dr and dc:  # a diagonal move needs both cells beside it free (no corner cutting)
            ok &= free[:h - dr, max(0, dc):w + min(0, dc)] & free[dr:, max(0, -dc):w - max(0, dc)]
        src = index[:h - dr, max(0, -dc):w - max(0, dc)][ok]
        dst = index[dr:, max(0, dc):w + min(0, dc)][ok]
        rows += [src, dst]
        cols += [dst, src]
        weights += [np.full(src.size, length * cell_m)] * 2
    return csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))


def distance_field(free: np.ndarray, sources: np.ndarray, cell_m: float, with_predecessors: bool = False):
    """-> (H, W) metres to the nearest source (and (H, W) int predecessors when asked; -9999 = none)."""
    free, sources = np.asarray(free, bool), np.asarray(sources, bool)
    starts = np.flatnonzero(sources)
    if starts.size == 0:
        field = np.full(free.shape, np.inf)
        return (field, np.full(free.shape, -9999)) if with_predecessors else field
    graph = grid_graph(free | sources, cell_m)
    out = dijkstra(graph, directed=False, indices=starts, min_only=True, return_predecessors=with_predecessors)
    if with_predecessors:
        return out[0].reshape(free.shape), out[1].reshape(free.shape)
    return out.reshape(free.shape)


def path_from(predecessors: np.ndarray, cell) -> list:
    """[(row, col)] from the source to `cell` following the predecessors (only for a cell at a finite
    distance: an unreachable cell, like the source, has no predecessor and gives [cell])."""
    w = predecessors.shape[1]
    flat = predecessors.ravel()
    node, path = int(cell[0]) * w + int(cell[1]), []
    while node >= 0:
        path.append(divmod(node, w))
        node = flat[node]
    return path[::-1]
