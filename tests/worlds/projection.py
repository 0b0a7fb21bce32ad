"""Cameras along a row looking north at a few points: the small world of the shared projection tests."""

from __future__ import annotations

import numpy as np

from schemas.types import Intrinsics

K = Intrinsics(500.0, 480.0, 320.0, 240.0, 640, 480)
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""camera looking north (ENU y), image x east, image y down"""
EPS = np.finfo(float).eps


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def world(n_cams: int = 5, n_pts: int = 7):
    """Cameras along a row 1.5 m up, yawed a little, and points 2-4 m north of them."""
    rng = np.random.default_rng(3)
    R = np.stack([rot_z(0.05 * (k - 2)) @ R_NORTH for k in range(n_cams)])
    c = np.stack([[0.3 * k, 0.0, 1.5] for k in range(n_cams)])
    X = np.stack([rng.uniform(-0.5, 1.5, n_pts), rng.uniform(2.0, 4.0, n_pts), rng.uniform(1.0, 2.0, n_pts)], 1)
    return R, c, X
