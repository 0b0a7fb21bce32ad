"""The metric length of the essential matrix's unit translation, from 3D points inside the masks (paper 002 §2.6).

Paper 002 rotates the masked 3D corners of one view and takes their offset from the other view's as the metric
translation (Eq. 23-24). Here only frame a has 3D points (landmarks or a LiDAR scan in camera a), so each
inlier keypoint of a that lies on a masked 3D point gives ``X_a``; its match in b is a ray ``x_b``, and the
scale ``s`` puts ``R X_a + s t_hat`` on that ray: ``x_b × (R X_a + s t_hat) = 0``, one least-squares equation
in ``s`` per point. The median over the points is the scale (robust to a wrong depth association).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from schemas.types import Intrinsics
from stages.common.projection import pixel_rays, project


def keypoint_depths(K: Intrinsics, points_a: np.ndarray, mask_a: np.ndarray, uv_a: np.ndarray,
                    radius_px: float) -> np.ndarray:
    """Depth [m] (camera a's z) of each keypoint ``uv_a (n, 2)`` from the nearest 3D point ``points_a (m, 3)``
    [m, camera a] that projects inside ``mask_a`` within ``radius_px``; NaN where none does."""
    uv, _ = project(K, points_a)
    inside = np.isfinite(uv).all(1)
    col = np.round(np.where(inside, uv[:, 0], -1)).astype(int)
    row = np.round(np.where(inside, uv[:, 1], -1)).astype(int)
    h, w = mask_a.shape
    inside &= (col >= 0) & (col < w) & (row >= 0) & (row < h)
    inside[inside] = mask_a[row[inside], col[inside]]
    depth = np.full(len(uv_a), np.nan)
    if not inside.any() or not len(uv_a):
        return depth
    dist, idx = cKDTree(uv[inside]).query(uv_a, k=1, distance_upper_bound=radius_px)
    hit = np.isfinite(dist)
    depth[hit] = points_a[inside][idx[hit], 2]
    return depth


def metric_scale(K: Intrinsics, R: np.ndarray, t_unit: np.ndarray, uv_a: np.ndarray, uv_b: np.ndarray,
                 depth_a: np.ndarray) -> tuple[float, int, float]:
    """The median scale ``s`` [m] of ``t = s t_unit`` over the keypoint pairs with a depth, their count, and the
    spread of the per-point scales: median absolute deviation / |median| (0 when every point agrees)."""
    ok = np.isfinite(depth_a) & (depth_a > 0)
    if not ok.any():
        return float("nan"), 0, float("nan")
    X_a = pixel_rays(K, uv_a[ok]) * depth_a[ok, None]
    x_b = pixel_rays(K, uv_b[ok])
    bt = np.cross(x_b, t_unit)                      # x_b × t_hat
    bRX = np.cross(x_b, X_a @ R.T)                  # x_b × R X_a
    denom = np.einsum("ij,ij->i", bt, bt)
    good = denom > 1e-12                            # a ray along t_hat carries no scale
    if not good.any():
        return float("nan"), 0, float("nan")
    s = -np.einsum("ij,ij->i", bt[good], bRX[good]) / denom[good]
    med = float(np.median(s))
    spread = float(np.median(np.abs(s - med)) / abs(med)) if med != 0 else float("inf")
    return med, int(good.sum()), spread
