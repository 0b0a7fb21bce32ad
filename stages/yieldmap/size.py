"""Apple radius from box sizes and landmark depths (paper eqs. 32-35), and the box-size noise estimate.

Per view: ``D = 1/2 (w z / fx + h z / fy)`` [m] with box width/height ``w, h`` [px],
depth ``z`` [m] and focal lengths ``fx, fy`` [px]; the view's radius is ``D / 2``.
An apple's radius is the median of the view radii over its largest-box views.
Volume ``V = 4/3 pi r^3`` and nominal mass ``m = rho_ref V`` with
``rho_ref = m_ref / (4/3 pi (d_ref / 2)^3)`` from the reference fruit (eq. 39).
"""

from __future__ import annotations

import math

import numpy as np

from stages.yieldmap.views import SizeViews


def reference_density(diameter_m: float, mass_kg: float) -> float:
    """Bulk density [kg/m^3] of a sphere of ``diameter_m`` [m] weighing ``mass_kg`` [kg]."""
    return mass_kg / sphere_volume(diameter_m / 2.0)


def sphere_volume(radius_m):
    """Volume [m^3] of spheres of radius ``radius_m`` [m] (scalar or array)."""
    return 4.0 / 3.0 * math.pi * np.power(radius_m, 3)


def view_radius(w_px, h_px, depth_m, fx: float, fy: float):
    """Per-view radius ``D/2`` [m] with ``D = (w z / fx + h z / fy) / 2``; broadcasts over arrays."""
    return 0.25 * depth_m * (w_px / fx + h_px / fy)


def masked_median(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Median over the last axis of the ``valid`` entries; NaN where a row has none.

    ``values`` and ``valid`` broadcast to the same shape ``(..., T)``; the result
    has shape ``(...)``. Invalid entries sort last, so the median of the ``n``
    valid ones sits at sorted positions ``(n - 1) // 2`` and ``n // 2``.
    """
    v = np.where(valid, values, np.inf)
    v = np.sort(v, axis=-1)
    n = np.broadcast_to(valid, v.shape).sum(axis=-1)
    lo = np.maximum((n - 1) // 2, 0)[..., None]
    hi = np.maximum(n // 2, 0)[..., None]
    hi = np.minimum(hi, v.shape[-1] - 1)
    med = 0.5 * (np.take_along_axis(v, lo, -1) + np.take_along_axis(v, hi, -1))[..., 0]
    return np.where(n > 0, med, np.nan)


def apple_radius(views: SizeViews, fx: float, fy: float) -> np.ndarray:
    """Radius [m] of every apple (NaN without a usable view), shape ``(N,)``."""
    return masked_median(view_radius(views.w_px, views.h_px, views.depth_m, fx, fy), views.valid)


def box_sigma(views: SizeViews, radius_m: np.ndarray, fx: float, fy: float, min_views: int = 3) -> float:
    """Robust pooled standard deviation [px] of box width and height about what radius and depth predict.

    A view of an apple of radius ``r`` at depth ``z`` should show a box of
    ``2 r fx / z`` by ``2 r fy / z`` px. The residuals of apples with at least
    ``min_views`` views (each scaled by ``sqrt(n / (n - 1))`` since ``r`` was
    fitted on the same views) give ``1.4826 MAD``. Depth errors of single views
    (pose noise) land here too, which makes the estimate conservative.
    Returns 0.0 when no apple has enough views.
    """
    n = views.n_views
    ok = (n >= min_views) & np.isfinite(radius_m)
    if not ok.any():
        return 0.0
    valid = views.valid[ok]
    z = views.depth_m[ok]
    r = radius_m[ok, None]
    scale = np.sqrt(n[ok] / (n[ok] - 1.0))[:, None]
    rw = (views.w_px[ok] - 2.0 * r * fx / np.where(valid, z, 1.0)) * scale
    rh = (views.h_px[ok] - 2.0 * r * fy / np.where(valid, z, 1.0)) * scale
    res = np.concatenate([rw[valid], rh[valid]])
    med = np.median(res)
    return float(1.4826 * np.median(np.abs(res - med)))
