"""Pinhole projection through camera-to-ENU poses, with one rule for points behind the camera.

Frames: a pose is ``T_wc`` in the optical frame (x right, y down, z forward): rotation ``R_wc`` whose columns
are the camera axes in ENU and camera centre ``centre`` [m, ENU]; a world point ``X`` is ``Xc = R_wc^T (X -
centre)`` in the camera. Pixels are full-resolution image coordinates of a rectified pinhole camera
(:class:`schemas.types.Intrinsics`, zero skew): ``u = fx x / z + cx``, ``v = fy y / z + cy``.

The rule for points behind the camera, the same everywhere: a point with camera depth ``z <= 0`` (or a
non-finite one) has no pixel (NaN ``uv``) and an infinite reprojection error, so it counts as above every
error threshold and is left out of moments (:func:`stages.refine.diagnostics.distribution`). Tests that need
to tell "consistent but behind the camera" from "inconsistent" test the depth sign themselves.

The functions work on plain arrays, so they serve :class:`stages.common.poses.Poses` and a solver's own
``(R, t)`` arrays alike; the pose arrays broadcast against the points.
"""

from __future__ import annotations

import numpy as np

from schemas.types import Intrinsics


def pixel_rays(K: Intrinsics, uv: np.ndarray) -> np.ndarray:
    """Camera-frame rays ``(n, 3)`` with z = 1 through pixels ``uv (n, 2)`` [px]."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    return np.stack([(uv[:, 0] - K.cx) / K.fx, (uv[:, 1] - K.cy) / K.fy, np.ones(len(uv))], axis=1)


def to_camera(X: np.ndarray, R_wc: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``R_wc^T (X - centre)``: world points ``X (..., 3)`` [m, ENU] in the optical frame [m].

    ``R_wc`` is one rotation ``(3, 3)`` for every point (one matrix product) or a stack ``(..., 3, 3)``
    that broadcasts with ``X`` and ``centre (..., 3)``.
    """
    d = np.asarray(X, np.float64) - centre
    if np.ndim(R_wc) == 2:
        return d @ R_wc
    return np.einsum("...ji,...j->...i", R_wc, d)


def to_world(Xc: np.ndarray, R_wc: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``R_wc Xc + centre``: optical-frame points ``Xc (..., 3)`` [m] in ENU [m] (inverse of :func:`to_camera`)."""
    Xc = np.asarray(Xc, np.float64)
    if np.ndim(R_wc) == 2:
        return Xc @ R_wc.T + centre
    return np.einsum("...ij,...j->...i", R_wc, Xc) + centre


def world_rays(K: Intrinsics, uv: np.ndarray, R_wc: np.ndarray) -> np.ndarray:
    """Unit viewing directions ``(n, 3)`` in ENU through pixels ``uv (n, 2)`` of a camera with rotation
    ``R_wc (3, 3)``."""
    d = pixel_rays(K, uv) @ R_wc.T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def project(K: Intrinsics, Xc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(..., 2)`` [px] and depths ``(...)`` [m] of optical-frame points ``Xc (..., 3)``; NaN pixels
    where the depth is not positive (module docstring)."""
    Xc = np.asarray(Xc, np.float64)
    z = Xc[..., 2]
    front = z > 0
    zs = np.where(front, z, 1.0)
    uv = np.stack([K.fx * Xc[..., 0] / zs + K.cx, K.fy * Xc[..., 1] / zs + K.cy], axis=-1)
    return np.where(front[..., None], uv, np.nan), z


def reprojection_px(K: Intrinsics, Xc: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixel distance ``(...)`` between the projection of optical-frame points ``Xc (..., 3)`` and measured
    pixels ``uv (..., 2)``; ``inf`` where the point has no pixel (behind or at the camera) or the result is
    not finite."""
    proj, _ = project(K, Xc)
    uv = np.asarray(uv, np.float64)
    err = np.hypot(proj[..., 0] - uv[..., 0], proj[..., 1] - uv[..., 1])
    return np.where(np.isfinite(err), err, np.inf)
