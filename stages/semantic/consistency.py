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

N_CLASSES = 4
"""MapClass values 0-3"""


def column_counts(xy: np.ndarray, labels: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Column of every point ``(N,)`` and the label counts per column ``(C, N_CLASSES)`` at resolution ``r`` [m]."""
    ij = np.floor((xy - xy.min(0)) / r).astype(np.int64)
    _, col = np.unique(ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1], return_inverse=True)
    counts = np.zeros((int(col.max()) + 1, N_CLASSES), np.int64)
    lab = labels >= 0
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
    """Labels after one pass of KNN boundary smoothing (Eq. 14)."""
    from scipy.spatial import cKDTree

    labels = np.asarray(labels, np.int8)
    if len(labels) <= k:
        return labels.copy()
    _, nn = cKDTree(xyz).query(xyz, k=k + 1, workers=workers)
    nl = labels[nn[:, 1:]]
    counts = np.stack([(nl == c).sum(1) for c in range(N_CLASSES)], 1)
    boundary = (nl != labels[:, None]).any(1)
    best = counts.argmax(1)
    share = counts.max(1) / k
    change = boundary & (share > majority)
    return np.where(change, best.astype(np.int8), labels)
