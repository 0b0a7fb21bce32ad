"""Displacement-based alignment of a trajectory to GNSS ENU (Kabsch / Umeyama).

Rotation (and optionally scale) come from displacement vectors between pairs
of samples at least ``min_displacement_m`` apart, which are blind to the
unknown translation; the translation then follows from the centroids.
Outlying pairs (multipath, bad pose) are removed by a MAD test and the fit
repeated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.errors import InputDataError


@dataclass(frozen=True)
class Similarity:
    """``x_enu = scale * R @ x + t``."""

    R: np.ndarray
    t: np.ndarray
    scale: float = 1.0

    def apply(self, x: np.ndarray) -> np.ndarray:
        return self.scale * (np.asarray(x, float) @ self.R.T) + self.t

    @classmethod
    def identity(cls) -> "Similarity":
        return cls(np.eye(3), np.zeros(3), 1.0)


def kabsch(src: np.ndarray, dst: np.ndarray, *, with_scale: bool, yaw_only: bool) -> tuple[np.ndarray, float]:
    """Rotation ``R`` (and scale) minimising ``sum |dst_i - s R src_i|^2`` for vectors (no centring)."""
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    if yaw_only:
        a, b = src[:, :2], dst[:, :2]
        H = a.T @ b
        yaw = np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        if with_scale:
            num = float(np.sum((a @ R[:2, :2].T) * b))
            den = float(np.sum(a * a))
            return R, num / den if den > 0 else 1.0
        return R, 1.0
    H = src.T @ dst
    U, S, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    D = np.diag([1.0, 1.0, d])
    R = Vt.T @ D @ U.T
    if with_scale:
        den = float(np.sum(src * src))
        return R, float(np.sum(S * np.diag(D)) / den) if den > 0 else 1.0
    return R, 1.0


def displacement_pairs(x: np.ndarray, min_disp: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)``, ``j > i``, where ``j`` is the first sample at least ``min_disp`` from ``i``."""
    n = len(x)
    if n < 2:
        return np.zeros(0, int), np.zeros(0, int)
    # cumulative path length lets us find, for every i, the first j whose travelled distance exceeds min_disp
    step = np.linalg.norm(np.diff(x, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    j = np.searchsorted(cum, cum + min_disp, side="left")
    i = np.arange(n)
    ok = j < n
    return i[ok], j[ok]


def align(traj: np.ndarray, gnss: np.ndarray, *, with_scale: bool, yaw_only: bool, min_disp: float,
          mad_k: float, iterations: int = 4) -> tuple[Similarity, np.ndarray]:
    """Fit ``gnss ~ s R traj + t`` from paired samples ``(N, 3)``; returns the transform and the inlier mask."""
    traj = np.asarray(traj, float)
    gnss = np.asarray(gnss, float)
    n = len(traj)
    if n < 3:
        raise InputDataError(f"alignment needs at least 3 GNSS fixes paired with poses, got {n}")
    inl = np.ones(n, bool)
    sim = Similarity.identity()
    for _ in range(iterations):
        idx = np.flatnonzero(inl)
        i, j = displacement_pairs(gnss[idx], min_disp)
        if len(i) < 2:
            raise InputDataError(
                f"alignment needs the trajectory to move at least {min_disp} m (georef.min_displacement_m); "
                f"the {len(idx)} paired GNSS fixes span {np.ptp(gnss[idx], axis=0).max():.2f} m")
        a = traj[idx[j]] - traj[idx[i]]
        b = gnss[idx[j]] - gnss[idx[i]]
        R, s = kabsch(a, b, with_scale=with_scale, yaw_only=yaw_only)
        t = gnss[idx].mean(axis=0) - s * (traj[idx].mean(axis=0) @ R.T)
        sim = Similarity(R, t, s)
        res = np.linalg.norm(sim.apply(traj) - gnss, axis=1)
        med = np.median(res[inl])
        mad = 1.4826 * np.median(np.abs(res[inl] - med))
        new = res <= med + mad_k * max(mad, 1e-3)
        if np.array_equal(new, inl):
            break
        inl = new
    return sim, inl
