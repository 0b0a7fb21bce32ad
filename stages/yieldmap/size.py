"""Apple radius from box sizes and landmark positions (paper eqs. 32-35), and the box-size noise estimate.

Paper model (``model="paper"``), per view: ``D = 1/2 (w z / fx + h z / fy)`` [m] with
box width/height ``w, h`` [px], depth ``z`` [m] and focal lengths ``fx, fy`` [px];
the view's radius is ``D / 2``.

Perspective model (``model="perspective"``, the default): a sphere of radius ``r``
whose centre is at ``(x, y, z)`` in the camera frame has a silhouette whose
horizontal extent is bounded by the two planes through the camera, parallel to
the image's y axis, tangent to the sphere. Writing such a plane ``x' = k z'``,
tangency is ``|x - k z| = r sqrt(1 + k^2)``, whose two roots span

    w = fx (k_max - k_min) = 2 fx r sqrt(x^2 + z^2 - r^2) / (z^2 - r^2)      [px]

(and the same with ``y``, ``fy`` for the height). On the optical axis (``x = 0``) and
for ``r << z`` this is the paper's ``w = 2 fx r / z``; off-axis the silhouette is
stretched by ``sqrt(x^2 + z^2) / z``, 1/cos of the off-axis angle, which the paper's
formula reads as a bigger fruit. :func:`radius_from_extent` inverts it exactly; the
view's radius is the mean of the radii from its width and its height.

An apple's radius is the median of the view radii over its size views (:mod:`stages.yieldmap.views`), each
box first scaled to the fruit's silhouette (:mod:`stages.yieldmap.box_response`).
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


def silhouette_extent(radius_m, lateral_m, depth_m, f_px):
    """Extent [px] along one image axis of a sphere's silhouette (see the module docstring); broadcasts."""
    z2r2 = depth_m * depth_m - radius_m * radius_m
    return 2.0 * f_px * radius_m * np.sqrt(lateral_m * lateral_m + z2r2) / z2r2


def radius_from_extent(extent_px, lateral_m, depth_m, f_px):
    """Radius [m] whose silhouette spans ``extent_px`` along an image axis; inverse of :func:`silhouette_extent`.

    With ``q = extent / (2 f)`` and ``s = r^2`` the extent equation squares to
    ``(q^2 + 1) s^2 - (2 q^2 z^2 + x^2 + z^2) s + q^2 z^4 = 0``; ``r < z`` is its
    smaller root, written ``2C / (B + sqrt(B^2 - 4AC))`` to stay accurate when ``q`` is small.
    """
    q2 = (np.asarray(extent_px, float) / (2.0 * f_px)) ** 2
    z2 = depth_m * depth_m
    b = 2.0 * q2 * z2 + lateral_m * lateral_m + z2
    c = q2 * z2 * z2
    disc = np.maximum(b * b - 4.0 * (q2 + 1.0) * c, 0.0)
    return np.sqrt(2.0 * c / (b + np.sqrt(disc)))


def view_radius(w_px, h_px, cam_m, fx: float, fy: float, model: str = "perspective"):
    """Per-view radius [m] from box ``w, h`` [px] and the landmark ``cam_m`` ``(..., 3)`` in the camera frame.

    ``model="paper"``: ``D/2`` with ``D = (w z / fx + h z / fy) / 2``; ``"perspective"``: the mean of the exact
    radii from the width and the height. Broadcasts over leading axes.
    """
    x, y, z = cam_m[..., 0], cam_m[..., 1], cam_m[..., 2]
    if model == "paper":
        return 0.25 * z * (w_px / fx + h_px / fy)
    return 0.5 * (radius_from_extent(w_px, x, z, fx) + radius_from_extent(h_px, y, z, fy))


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


def apple_radius(views: SizeViews, fx: float, fy: float, model: str = "perspective") -> np.ndarray:
    """Radius [m] of every apple (NaN without a usable view), shape ``(N,)``."""
    cam = np.where(views.valid[..., None], views.cam_m, 1.0)
    return masked_median(view_radius(views.w_px, views.h_px, cam, fx, fy, model), views.valid)


def box_sigma(views: SizeViews, radius_m: np.ndarray, fx: float, fy: float, min_views: int = 3,
              model: str = "perspective") -> float:
    """Robust pooled standard deviation [px] of box width and height about what radius and depth predict.

    A view of an apple of radius ``r`` at camera position ``(x, y, z)`` should show a
    box of :func:`silhouette_extent` ``(r, x, z, fx)`` by ``(r, y, z, fy)`` px (the paper model:
    ``2 r fx / z`` by ``2 r fy / z``). The residuals of apples with at least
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
    cam = np.where(valid[..., None], views.cam_m[ok], np.array([0.0, 0.0, 1.0]))
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    r = radius_m[ok, None]
    scale = np.sqrt(n[ok] / (n[ok] - 1.0))[:, None]
    if model == "paper":
        pw, ph = 2.0 * r * fx / z, 2.0 * r * fy / z
    else:
        pw, ph = silhouette_extent(r, x, z, fx), silhouette_extent(r, y, z, fy)
    rw = (views.w_px[ok] - pw) * scale
    rh = (views.h_px[ok] - ph) * scale
    res = np.concatenate([rw[valid], rh[valid]])
    med = np.median(res)
    return float(1.4826 * np.median(np.abs(res - med)))
