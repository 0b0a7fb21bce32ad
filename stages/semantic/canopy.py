"""Trees found in the LiDAR map and their canopy metrics: height, width, length, volume, leaf-point density.

Trunks: the non-ground points in a band under the canopy (``trunk_band_m`` above the local ground) clustered
in XY; each cluster's mean is a tree. The row direction is the axial mean of the drive's steps (a vehicle
drives along the rows; turns are short), and trees are grouped into rows where the across-row gap between
consecutive trunks exceeds ``row_gap_m``. A canopy point belongs to its nearest trunk in XY when within
``tree_radius_m`` along the row and ``max_half_width_m`` across it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.semantic import MapClass
from stages.common.dbscan import dbscan

TRUNK_BAND_M = (0.1, 0.45)
"""heights above ground searched for trunks [m]: under the palmette canopy (it starts about 0.5 m up)"""
TRUNK_EPS_M = 0.15
"""XY DBSCAN radius of a trunk's points [m] (trunks are under 0.1 m thick, trees about 1 m apart)"""
TRUNK_MIN_POINTS = 5
"""least band points of a trunk [-]"""
ROW_GAP_M = 1.0
"""an across-row gap wider than this between sorted trunks starts a new row [m] (rows are ~3.5 m apart)"""
MAX_HALF_WIDTH_M = 1.2
"""canopy points farther than this across the row from their trunk belong to no tree [m]"""


def _dot2(xy: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``xy (N, 2) . v (2,)`` elementwise, not by BLAS: OpenBLAS's threaded matrix-vector product may round
    differently with its thread count (a Dask worker runs it on one thread), so the metrics would not be bit
    for bit the same under every scheduler."""
    return xy[:, 0] * v[0] + xy[:, 1] * v[1]


def row_direction(centres: np.ndarray) -> np.ndarray:
    """Unit XY direction ``(2,)`` of the rows: the length-weighted axial mean of the trajectory's steps."""
    d = np.diff(np.asarray(centres, np.float64)[:, :2], axis=0)
    if not len(d):
        return np.array([0.0, 1.0])
    ang = np.arctan2(d[:, 1], d[:, 0])
    w = np.hypot(d[:, 0], d[:, 1])
    a = 0.5 * np.arctan2((w * np.sin(2 * ang)).sum(), (w * np.cos(2 * ang)).sum())
    return np.array([np.cos(a), np.sin(a)])


@dataclass(frozen=True)
class Trees:
    """``base (T, 3)`` [m, ENU] trunk positions at ground level, ``row (T,)`` 0-based rows."""

    base: np.ndarray
    row: np.ndarray


def find_trees(xyz: np.ndarray, height: np.ndarray, along: np.ndarray) -> Trees:
    """Trunks of non-ground points ``xyz (N, 3)`` with heights above ground ``height (N,)`` [m]; ``along (2,)``
    the row direction."""
    band = (height >= TRUNK_BAND_M[0]) & (height <= TRUNK_BAND_M[1])
    p = xyz[band]
    if len(p) < TRUNK_MIN_POINTS:
        return Trees(np.zeros((0, 3)), np.zeros(0, np.int64))
    lab = dbscan(p[:, :2], TRUNK_EPS_M, TRUNK_MIN_POINTS)
    ok = lab >= 0
    if not ok.any():
        return Trees(np.zeros((0, 3)), np.zeros(0, np.int64))
    n = np.bincount(lab[ok])
    xy = np.stack([np.bincount(lab[ok], p[ok, k]) for k in (0, 1)], 1) / n[:, None]
    z = np.bincount(lab[ok], p[ok, 2] - height[band][ok]) / n
    across = _dot2(xy, np.array([-along[1], along[0]]))
    order = np.argsort(across)
    row = np.zeros(len(xy), np.int64)
    row[order] = np.cumsum(np.r_[0, np.diff(across[order]) > ROW_GAP_M])
    return Trees(np.c_[xy, z], row)


def trunk_distance(xy: np.ndarray, trees: Trees) -> np.ndarray:
    """XY distance ``(N,)`` [m] of points ``xy (N, 2)`` to the nearest trunk (inf without trees)."""
    from scipy.spatial import cKDTree

    if not len(trees.base):
        return np.full(len(xy), np.inf)
    # every point of the map asks: all cores (each query exact and independent, so the same distances)
    return cKDTree(trees.base[:, :2]).query(xy, workers=-1)[0]


@dataclass(frozen=True)
class Canopy:
    """Per tree: ``height, width, length (T,)`` [m], ``volume (T,)`` [m^3], ``leaf_points (T,)``,
    ``tree_of_point (N,)`` (-1 none)."""

    height: np.ndarray
    width: np.ndarray
    length: np.ndarray
    volume: np.ndarray
    leaf_points: np.ndarray
    tree_of_point: np.ndarray


def assign(xy: np.ndarray, trees: Trees, along: np.ndarray, tree_radius_m: float) -> np.ndarray:
    """Nearest tree ``(N,)`` of points ``xy (N, 2)`` within the tree's share of the row; -1 for none."""
    from scipy.spatial import cKDTree

    if not len(trees.base):
        return np.full(len(xy), -1, np.int64)
    _, t = cKDTree(trees.base[:, :2]).query(xy, workers=-1)  # as trunk_distance: the same answer on any cores
    d = xy - trees.base[t, :2]
    a = _dot2(d, along)
    c = _dot2(d, np.array([-along[1], along[0]]))
    return np.where((np.abs(a) <= tree_radius_m) & (np.abs(c) <= MAX_HALF_WIDTH_M), t, -1)


def occupied_voxels(xyz: np.ndarray, voxel_m: float) -> int:
    """How many cubes of side ``voxel_m`` [m] hold at least one of the points ``xyz (N, 3)`` (N >= 1): one integer
    key per cube within the points' own bounding box, so that a 1-D ``unique`` counts them (several times
    faster than ``unique`` over rows)."""
    cell = np.floor(xyz / voxel_m).astype(np.int64)
    cell -= cell.min(0)
    span = cell.max(0) + 1
    return len(np.unique((cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]))


def canopy_metrics(xyz: np.ndarray, height: np.ndarray, labels: np.ndarray, trees: Trees, along: np.ndarray,
                   tree_radius_m: float, voxel_m: float, height_pct: float = 99.9, width_pct: float = 99.5) -> Canopy:
    """Metrics of the wood, leaf and fruit points ``xyz (N, 3)`` (heights ``(N,)`` [m], ``labels (N,)``): height
    the ``height_pct`` percentile, width and length the ``width_pct`` to ``100 - width_pct`` spread."""
    T = len(trees.base)
    canopy = (labels == MapClass.WOOD) | (labels == MapClass.LEAF) | (labels == MapClass.FRUIT)
    tree = np.where(canopy, assign(xyz[:, :2], trees, along, tree_radius_m), -1)
    across_dir = np.array([-along[1], along[0]])
    h, w, ln, vol, leaf = (np.full(T, np.nan) for _ in range(5))
    has = tree >= 0
    order = np.argsort(tree[has], kind="stable")
    tid = tree[has][order]
    P, H, Lb = xyz[has][order], height[has][order], labels[has][order]
    bounds = np.searchsorted(tid, np.arange(T + 1))
    for t in range(T):  # one vectorised block per tree (tens of trees), never per point
        s = slice(bounds[t], bounds[t + 1])
        if bounds[t + 1] - bounds[t] < 10:
            continue
        d = P[s, :2] - trees.base[t, :2]
        h[t] = np.percentile(H[s], height_pct)
        w[t] = np.subtract(*np.percentile(_dot2(d, across_dir), [width_pct, 100 - width_pct]))
        ln[t] = np.subtract(*np.percentile(_dot2(d, along), [width_pct, 100 - width_pct]))
        vol[t] = occupied_voxels(P[s], voxel_m) * voxel_m ** 3
        leaf[t] = int((Lb[s] == MapClass.LEAF).sum())
    return Canopy(h, w, ln, vol, np.nan_to_num(leaf).astype(np.int64), tree)
