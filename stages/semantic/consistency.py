"""3D consistency of the fused labels: multi-scale column-grid refinement (Eq. 13) and KNN smoothing (Eq. 14).

Column grid: the XY plane is cut into columns of side ``r`` spanning all heights; in a column whose most
common label has a share of at least ``gamma`` among its labelled points, the points take that label (all of
them as in the paper, or only the unlabelled ones). The resolutions run coarse to fine, each pass on the
previous one's labels.

KNN smoothing: a boundary point is one whose ``k`` nearest neighbours do not all share its label; it takes
their most common label when that label's share exceeds ``majority`` (paper: 60 %). Both act on the
non-ground points given; unlabelled points (-1) vote for nothing.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import UNLABELLED
from stages.common.lidarmap import SOR_LEAF_SIZE

N_CLASSES = 4
"""MapClass values 0-3"""
QUERY_BLOCK = 262_144
"""boundary points per block of the KNN smoothing's neighbour search [-]"""


def column_counts(xy: np.ndarray, labels: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Column of every point ``(N,)`` and the label counts per column ``(C, N_CLASSES)`` at resolution ``r`` [m].

    The columns are the cells of the map's XY bounding grid (empty ones count nothing) when that grid has no
    more cells than points, else the occupied cells numbered by :func:`numpy.unique`: the grouping, and so
    every result, is the same; the dense grid needs no sort."""
    lo = xy.min(0)
    i, j = (np.floor((xy[:, a] - lo[a]) / r).astype(np.int64) for a in (0, 1))
    ny = int(j.max()) + 1
    key = i * ny + j
    del i, j
    cells = int(key.max()) + 1
    lab = labels >= 0
    if cells <= max(len(key), 1 << 16):
        counts = np.bincount(key[lab] * N_CLASSES + labels[lab].astype(np.int64),
                             minlength=cells * N_CLASSES).reshape(cells, N_CLASSES)
        return key, counts
    _, col = np.unique(key, return_inverse=True)
    counts = np.zeros((int(col.max()) + 1, N_CLASSES), np.int64)
    np.add.at(counts, (col[lab], labels[lab].astype(np.int64)), 1)
    return col, counts


def grid_refine(xyz: np.ndarray, labels: np.ndarray, resolutions_m, gamma: float, only_unlabelled: bool) -> np.ndarray:
    """Labels after the column-grid passes at each resolution in ``resolutions_m`` (coarse to fine)."""
    out = np.asarray(labels, np.int8).copy()
    if not len(out):
        return out
    for r in resolutions_m:
        col, counts = column_counts(xyz[:, :2], out, float(r))
        total = counts.sum(1)
        dom = counts.argmax(1)
        ok = (total > 0) & (counts.max(1) >= gamma * np.maximum(total, 1))
        change = ok[col] & ((out == UNLABELLED) if only_unlabelled else True)
        out = np.where(change, dom[col].astype(np.int8), out)
    return out


def knn_smooth(xyz: np.ndarray, labels: np.ndarray, k: int, majority: float, workers: int = 1) -> np.ndarray:
    """Labels after one pass of KNN boundary smoothing (Eq. 14).

    Only the points that may be on a boundary are searched: :func:`interior` proves the rest have ``k``
    neighbours of their own label alone, so the result is the same as searching every point."""
    from scipy.spatial import cKDTree

    labels = np.asarray(labels, np.int8)
    if len(labels) <= k:
        return labels.copy()
    todo = np.flatnonzero(~interior(xyz, labels, k))
    if not len(todo):
        return labels.copy()
    # the outlier filter's layout (sliding midpoint, no node compaction): built in 0.45 of the balanced tree's
    # time on the quarter paper-lite block's 7.5 M points. The neighbours are exact in any layout; only which of
    # two equidistant k-th neighbours is taken could differ, and on that block every one was the same
    tree = cKDTree(xyz, leafsize=SOR_LEAF_SIZE, balanced_tree=False, compact_nodes=False)
    out = labels.copy()
    for a in range(0, len(todo), QUERY_BLOCK):  # each query is independent: blocks bound the (n, k) arrays
        block = todo[a:a + QUERY_BLOCK]
        _, nn = tree.query(xyz[block], k=k + 1, workers=workers)
        own = labels[block]
        nl = labels[nn[:, 1:]]  # the first is the point itself
        del nn
        counts = np.stack([(nl == c).sum(1) for c in range(N_CLASSES)], 1)
        boundary = (nl != own[:, None]).any(1)
        best = counts.argmax(1)
        share = counts.max(1) / k
        change = boundary & (share > majority)
        out[block[change]] = best[change].astype(np.int8)
    return out


def interior(xyz: np.ndarray, labels: np.ndarray, k: int, cell_m: float = 0.15) -> np.ndarray:
    """Points ``(N,) bool`` whose ``k`` nearest neighbours all share their label, proven without a search.

    With cubes of side ``s``: a cube holding at least ``k + 1`` points puts each of its points' ``k``-th
    neighbour within the cube's diagonal ``s sqrt(3) < 2 s``, so inside the 5 x 5 x 5 cubes around it (whose
    faces are at least ``2 s`` away); if those 125 cubes hold one label only, so do the ``k`` neighbours."""
    from scipy.ndimage import maximum_filter

    ijk = np.floor((xyz - xyz.min(0)) / cell_m).astype(np.int64) + 2
    shape = tuple(int(v) for v in ijk.max(0) + 3)
    if np.prod(shape, dtype=np.float64) > 2e8:  # a map too large for a dense grid: search every point
        return np.zeros(len(labels), bool)
    flat = np.ravel_multi_index(ijk.T, shape)
    count = np.bincount(flat, minlength=int(np.prod(shape)))
    kinds = np.zeros(count.shape, np.uint8)  # bit c + 1 set: a point of label c (-1 ... 3) in the cube
    np.bitwise_or.at(kinds, flat, (1 << (labels.astype(np.int64) + 1)).astype(np.uint8))
    mixed = np.zeros(count.shape, np.uint8)
    for bit in range(N_CLASSES + 1):
        present = maximum_filter(((kinds >> bit) & 1).reshape(shape), size=5, mode="constant").ravel()
        mixed += present
    return (count[flat] >= k + 1) & (mixed[flat] == 1)
