"""DBSCAN (Ester et al. 1996) that gives the same labels on every run, whatever the thread count.

Open3D's ``cluster_dbscan`` runs its neighbour search on OpenMP threads, and its KD-tree's results depend on
them (isl-org/Open3D#6349): the same map gave different trunks in a 2-thread process and in a Dask worker
limited to 1 thread. Here the neighbour pairs come from SciPy's KD-tree (exact, order-independent), the
clusters are the connected components of the core points, and every label is a pure function of the points:

- a point is *core* when at least ``min_points`` points (itself included) lie within ``eps`` of it;
- clusters are the connected components of core points joined by pairs within ``eps``, numbered by their
  lowest point index (so the first cluster holds point 0's component when point 0 is core);
- a border point (not core, within ``eps`` of a core point) joins the cluster of its lowest-index core
  neighbour; the rest are noise, label -1.
"""

from __future__ import annotations

import numpy as np


def dbscan(points: np.ndarray, eps: float, min_points: int) -> np.ndarray:
    """Labels ``(N,)`` int64 of ``points (N, D)``: clusters 0, 1, ... by lowest member index; -1 noise."""
    # SciPy loads in ~0.5 s: imported here, not at import time, which every CLI call would pay
    from scipy.spatial import cKDTree

    p = np.asarray(points, np.float64)
    n = len(p)
    labels = np.full(n, -1, np.int64)
    if n == 0:
        return labels
    pairs = cKDTree(p).query_pairs(float(eps), output_type="ndarray").astype(np.int64).reshape(-1, 2)
    degree = 1 + np.bincount(pairs[:, 0], minlength=n) + np.bincount(pairs[:, 1], minlength=n)
    core = degree >= int(min_points)
    if not core.any():
        return labels
    labels[core] = _core_components(pairs, core, n)
    _attach_border(labels, pairs, core)
    return labels


def _core_components(pairs: np.ndarray, core: np.ndarray, n: int) -> np.ndarray:
    """Component of each core point, renumbered 0, 1, ... in the order of its lowest core point."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    both = pairs[core[pairs[:, 0]] & core[pairs[:, 1]]]
    graph = coo_matrix((np.ones(len(both), np.int8), (both[:, 0], both[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    comp = comp[core]
    _, first = np.unique(comp, return_index=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[np.searchsorted(np.unique(comp), comp)]


def _attach_border(labels: np.ndarray, pairs: np.ndarray, core: np.ndarray) -> None:
    """Give each border point the label of its lowest-index core neighbour, in place."""
    a = np.r_[pairs[:, 0], pairs[:, 1]]
    b = np.r_[pairs[:, 1], pairs[:, 0]]
    edge = ~core[a] & core[b]
    if not edge.any():
        return
    a, b = a[edge], b[edge]
    order = np.lexsort((b, a))
    a, b = a[order], b[order]
    first = np.r_[True, a[1:] != a[:-1]]
    labels[a[first]] = labels[b[first]]


__all__ = ["dbscan"]
