"""Least-squares rigid transform between corresponding points (Kabsch / Umeyama without scale), any dimension."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RigidFit:
    """``dst ~ R @ src + t`` and the residual of every pair."""

    R: np.ndarray
    """``(d, d)`` proper rotation (det +1)"""
    t: np.ndarray
    """``(d,)`` translation, in the units of the points"""
    residuals: np.ndarray
    """``(N,)`` distance ``|R src_i + t - dst_i|`` per pair"""

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals ** 2)))


def kabsch(src: np.ndarray, dst: np.ndarray) -> RigidFit:
    """The rotation and translation minimising ``sum |R src_i + t - dst_i|^2`` over pairs ``(N, d)``.

    SVD of the cross-covariance; the sign of the last singular direction is flipped when needed so the
    result is a rotation, never a reflection (Umeyama 1991, without the scale).
    """
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or len(src) < src.shape[1]:
        raise ValueError(f"kabsch: need matching (N, d) point sets with N >= d, got {src.shape} and {dst.shape}")
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.eye(src.shape[1])
    D[-1, -1] = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ D @ U.T
    t = cd - R @ cs
    res = np.linalg.norm(src @ R.T + t - dst, axis=1)
    return RigidFit(R=R, t=t, residuals=res)
