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


def fruit_clusters(xyz: np.ndarray, config: ClusterConfig, viewpoints_xy: np.ndarray | None = None) -> Clusters:
    """Clusters of fruit points ``xyz (F, 3)`` [m, ENU]: DBSCAN (``eps_m``, ``min_points``), then the radius
    gate ``min_radius_m <= radius <= max_radius_m``; each centre moved ``centre_offset_m`` away from the nearest
    of ``viewpoints_xy (V, 2)`` [m] (the drive) when both are given."""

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
    centre = centre[keep]
    if config.centre_offset_m > 0 and viewpoints_xy is not None and len(viewpoints_xy) and len(centre):
        centre = behind_surface(centre, np.asarray(viewpoints_xy, np.float64), config.centre_offset_m)
    return Clusters(centre, extent[keep], radius[keep], n[keep].astype(np.int64))


def behind_surface(centre: np.ndarray, viewpoints_xy: np.ndarray, offset_m: float) -> np.ndarray:
    """``centre (C, 3)`` [m] moved ``offset_m`` horizontally away from the nearest viewpoint in ``viewpoints_xy``."""
    from scipy.spatial import cKDTree

    d = centre[:, :2] - viewpoints_xy[cKDTree(viewpoints_xy).query(centre[:, :2])[1]]
    norm = np.hypot(d[:, 0], d[:, 1])
    out = centre.copy()
    out[:, :2] += offset_m * d / np.where(norm > 0, norm, 1.0)[:, None]
    return out
