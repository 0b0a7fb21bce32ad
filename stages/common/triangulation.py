"""Linear multi-view triangulation (DLT, paper eq. 11-13), batched over many tracks at once.

Each view contributes the two rows ``x P3 - P1`` and ``y P3 - P2`` of ``A X = 0``, where ``x, y`` are
normalised image coordinates (``K^-1 [u v 1]``) and ``P = [R_cw | -R_cw c]`` the view's camera matrix
without intrinsics. Working in normalised coordinates, with every row scaled to unit length and the world
origin moved near the cameras (callers pass centres relative to a per-track origin), keeps ``A`` well
conditioned at ENU coordinates of hundreds of metres.
"""

from __future__ import annotations

import numpy as np

RANK_TOL = 1e-9
"""relative size below which a singular value of ``A`` counts as zero: a second null direction means the
rays do not fix a point (all views from one place, or a view pair that sees along one line)"""


def dlt(xn: np.ndarray, R_cw: np.ndarray, centre: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate one point per batch row from its masked views.

    ``xn`` ``(B, V, 2)`` normalised image coordinates, ``R_cw`` ``(B, V, 3, 3)`` world-to-camera rotations,
    ``centre`` ``(B, V, 3)`` camera centres [m] in the caller's (shifted) world frame, ``mask`` ``(B, V)``
    views to use. Returns points ``(B, 3)`` [m, same frame] and ``ok`` ``(B,)``: at least two views, a
    one-dimensional null space and a finite point. Rows that are not ``ok`` hold NaN.
    """
    B, V = mask.shape
    t = -np.einsum("bvij,bvj->bvi", R_cw, centre)
    P = np.concatenate([R_cw, t[..., None]], axis=-1)  # (B, V, 3, 4)
    rows = np.stack([xn[..., 0:1] * P[..., 2, :] - P[..., 0, :], xn[..., 1:2] * P[..., 2, :] - P[..., 1, :]],
                    axis=2)  # (B, V, 2, 4)
    norm = np.linalg.norm(rows, axis=-1, keepdims=True)
    use = mask[..., None, None] & (norm > 0) & np.isfinite(rows).all(-1, keepdims=True)
    rows = np.where(use, rows / np.where(norm > 0, norm, 1.0), 0.0).reshape(B, 2 * V, 4)
    if B == 0:
        return np.zeros((0, 3)), np.zeros(0, bool)
    _, s, vt = np.linalg.svd(rows, full_matrices=False)
    h = vt[:, -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        X = h[:, :3] / h[:, 3:4]
    ok = ((mask.sum(1) >= 2) & (s[:, -2] > RANK_TOL * s[:, 0]) & (np.abs(h[:, 3]) > RANK_TOL)
          & np.isfinite(X).all(1))
    return np.where(ok[:, None], X, np.nan), ok


def normalise(uv: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Normalised image coordinates ``(..., 2)`` of pixel coordinates ``(..., 2)`` (zero skew)."""
    return np.stack([(uv[..., 0] - cx) / fx, (uv[..., 1] - cy) / fy], axis=-1)
