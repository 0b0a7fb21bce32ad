"""The parallax of a triangulated point: the widest angle between the rays of the views that see it."""

from __future__ import annotations

import numpy as np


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
