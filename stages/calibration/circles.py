"""RANSAC circles of a known radius in the plane, refined by least squares on their inliers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CircleFit:
    """A circle of known radius fitted to 2D points."""

    centre: np.ndarray
    """``(2,)`` centre, in the units of the points"""
    inliers: np.ndarray
    """``(N,)`` bool: points within the tolerance band of the circle"""
    rms: float
    """RMS of ``|p - centre| - radius`` over the inliers"""


def candidate_centres(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Both centres ``(2, M, 2)`` of the circles of ``radius`` through point pairs ``a, b (M, 2)``; pairs
    further apart than the diameter get the midpoint (they are scored like any candidate, and lose)."""
    m = (a + b) / 2
    d = b - a
    L = np.linalg.norm(d, axis=1, keepdims=True)
    h = np.sqrt(np.clip(radius ** 2 - (L / 2) ** 2, 0.0, None))
    perp = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(L, 1e-12)
    return np.stack([m + h * perp, m - h * perp])


def refine_centre(points: np.ndarray, centre: np.ndarray, radius: float, iterations: int = 10) -> np.ndarray:
    """Gauss-Newton on ``sum (|p - c| - radius)^2`` from ``centre`` (the radius is known, only c moves)."""
    c = np.asarray(centre, float).copy()
    for _ in range(iterations):
        v = points - c
        dist = np.maximum(np.linalg.norm(v, axis=1), 1e-12)
        J = -v / dist[:, None]  # d(|p - c|)/dc
        r = dist - radius
        step, *_ = np.linalg.lstsq(J, -r, rcond=None)
        c += step
        if np.linalg.norm(step) < 1e-9:
            break
    return c


def ransac_circle(points: np.ndarray, radius: float, tol: float, iterations: int, rng: np.random.Generator,
                  forbidden: np.ndarray | None = None) -> CircleFit | None:
    """The circle of ``radius`` through the most of ``points (N, 2)`` within ``tol``, or None (fewer than 3 points).

    Each draw of two points gives two candidate centres. A candidate with any ``forbidden`` point (material
    that a hole cannot contain) closer than ``radius - 2 tol`` to it is rejected. The best candidate (most
    inliers, then the smallest RMS) is refined by least squares on its inliers, twice.
    """
    points = np.asarray(points, float)
    if len(points) < 3:
        return None
    ij = rng.integers(0, len(points), size=(iterations, 2))
    ij = ij[ij[:, 0] != ij[:, 1]]
    cands = candidate_centres(points[ij[:, 0]], points[ij[:, 1]], radius).reshape(-1, 2)
    err = np.abs(np.linalg.norm(points[None, :, :] - cands[:, None, :], axis=2) - radius)
    inl = err < tol
    score = inl.sum(axis=1).astype(float)
    if forbidden is not None and len(forbidden):
        from scipy.spatial import cKDTree

        near, _ = cKDTree(forbidden).query(cands, k=1)
        score[near < radius - 2 * tol] = -1.0
    rms = np.sqrt(np.where(inl, err ** 2, 0.0).sum(axis=1) / np.maximum(inl.sum(axis=1), 1))
    best = int(np.lexsort((rms, -score))[0])
    if score[best] < 3:
        return None
    centre = cands[best]
    mask = inl[best]
    for _ in range(2):
        centre = refine_centre(points[mask], centre, radius)
        e = np.abs(np.linalg.norm(points - centre, axis=1) - radius)
        mask = e < tol
        if mask.sum() < 3:
            return None
    e = np.abs(np.linalg.norm(points[mask] - centre, axis=1) - radius)
    return CircleFit(centre=centre, inliers=mask, rms=float(np.sqrt(np.mean(e ** 2))))
