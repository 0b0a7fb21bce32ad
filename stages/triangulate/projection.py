"""Camera-frame coordinates, depth, reprojection error and parallax of points, vectorised."""

from __future__ import annotations

import numpy as np


def to_camera(X: np.ndarray, R_wc: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``R_wc^T (X - c)``: points ``(..., 3)`` in the optical frame (x right, y down, z forward) [m].

    ``X``, ``R_wc`` ``(..., 3, 3)`` and ``centre`` ``(..., 3)`` broadcast against each other.
    """
    return np.einsum("...ji,...j->...i", R_wc, X - centre)


def reprojection_px(Xc: np.ndarray, xn: np.ndarray, fx: float, fy: float) -> np.ndarray:
    """Pixel distance ``(...)`` between the projection of camera-frame points ``Xc (..., 3)`` and the
    measured normalised coordinates ``xn (..., 2)``; points at zero depth give ``inf``.

    A point behind the camera is projected through the same pinhole formula (its mirror image), so a
    reprojection-only test can tell "consistent but behind the camera" from "inconsistent".
    """
    z = Xc[..., 2]
    safe = np.where(z != 0, z, 1.0)
    ex = fx * (Xc[..., 0] / safe - xn[..., 0])
    ey = fy * (Xc[..., 1] / safe - xn[..., 1])
    err = np.hypot(ex, ey)
    return np.where((z != 0) & np.isfinite(err), err, np.inf)


def max_parallax_deg(X: np.ndarray, centre: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Largest angle [deg] between the rays from the masked camera centres to each point (paper eq. 15).

    ``X`` ``(B, 3)``, ``centre`` ``(B, V, 3)``, ``mask`` ``(B, V)``. Rows with fewer than two masked views
    give 0.
    """
    ray = X[:, None, :] - centre
    n = np.linalg.norm(ray, axis=-1, keepdims=True)
    ray = np.where(mask[..., None] & (n > 0), ray / np.where(n > 0, n, 1.0), 0.0)
    cos = np.einsum("bvi,bwi->bvw", ray, ray)
    pair = mask[:, :, None] & mask[:, None, :]
    cos = np.where(pair, cos, 1.0)
    ang = np.degrees(np.arccos(np.clip(cos.min(axis=(1, 2)), -1.0, 1.0)))
    return np.where(np.isfinite(X).all(1), ang, 0.0)
