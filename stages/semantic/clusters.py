"""Fruit clusters: DBSCAN on the map's fruit points, kept when their radius fits a fruit (paper 004 §3.3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.common.dbscan import dbscan
from stages.semantic.config import ClusterConfig


@dataclass(frozen=True)
class Clusters:
    """``centre (C, 3)`` [m, ENU], ``extent (C, 3)`` [m], ``radius (C,)`` [m] (half the largest extent),
    ``n_points (C,)``."""

    centre: np.ndarray
    extent: np.ndarray
    radius: np.ndarray
    n_points: np.ndarray


def fruit_clusters(xyz: np.ndarray, config: ClusterConfig) -> Clusters:
    """Clusters of fruit points ``xyz (F, 3)`` [m, ENU]: DBSCAN (``eps_m``, ``min_points``), then the radius
    gate ``min_radius_m <= radius <= max_radius_m``."""

    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    none = Clusters(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64))
    if len(xyz) < config.min_points:
        return none
    lab = dbscan(xyz, config.eps_m, config.min_points)
    ok = lab >= 0
    if not ok.any():
        return none
    lab, pts = lab[ok], xyz[ok]
    n = np.bincount(lab)
    order = np.argsort(lab, kind="stable")
    first = np.r_[0, np.cumsum(n)[:-1]]
    s = pts[order]
    centre = np.add.reduceat(s, first, axis=0) / n[:, None]
    extent = np.maximum.reduceat(s, first, axis=0) - np.minimum.reduceat(s, first, axis=0)
    radius = extent.max(1) / 2
    keep = (n > 0) & (radius >= config.min_radius_m) & (radius <= config.max_radius_m)
    return Clusters(centre[keep], extent[keep], radius[keep], n[keep].astype(np.int64))
