"""Rigid transforms as 4x4 matrices and rotation helpers (vectorised over leading axes)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Homogeneous transforms ``(..., 4, 4)`` from rotations ``(..., 3, 3)`` and translations ``(..., 3)``."""
    R = np.asarray(R, float)
    t = np.asarray(t, float)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    return make_T(Rt, -np.einsum("...ij,...j->...i", Rt, t))


def rot_x(a: float) -> np.ndarray:
    """Rotation about x by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(a) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` about z by ``a`` [rad] (scalar or array)."""
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` from rotation vectors ``(N, 3)`` [rad]."""
    return Rotation.from_rotvec(np.asarray(v, float).reshape(-1, 3)).as_matrix()


def rpy_to_matrix(rpy_deg) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` from ``(roll, pitch, yaw)`` [deg]."""
    r, p, y = np.radians(np.asarray(rpy_deg, float))
    return Rotation.from_euler("ZYX", [y, p, r]).as_matrix()


def angle_between(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Rotation angle of ``Ra^T Rb`` per pair ``(N,)`` [rad]."""
    M = np.einsum("nji,njk->nik", Ra, Rb)
    c = (np.trace(M, axis1=1, axis2=2) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))
