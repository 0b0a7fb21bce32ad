"""Frozen value types shared by stages: camera intrinsics and rigid poses.

Poses are camera-to-world (``T_wc``): a point ``p_c`` in the camera's optical
frame (x right, y down, z forward) maps to ``R @ p_c + t`` in the world frame.
Quaternions are stored ``(qx, qy, qz, qw)`` (ROS order, Hamilton convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.errors import InputDataError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a rectified camera, in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_camera_table(cls, camera: pa.Table) -> "Intrinsics":
        """Intrinsics from the first row of a ``camera`` artifact."""
        if camera.num_rows == 0:
            raise InputDataError("camera artifact has no rows: the run recorded no CameraInfo / intrinsics file")
        row = {k: v[0] for k, v in camera.to_pydict().items()}
        return cls(
            fx=float(row["fx_px"]), fy=float(row["fy_px"]), cx=float(row["cx_px"]), cy=float(row["cy_px"]),
            width=int(row["width_px"]), height=int(row["height_px"]),
        )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` from quaternions ``(N, 4)`` in ``(qx, qy, qz, qw)`` order."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternions ``(N, 4)`` in ``(qx, qy, qz, qw)`` order with ``qw >= 0`` from rotations ``(N, 3, 3)``."""
    R = np.asarray(R, dtype=np.float64)
    flat = R.reshape(-1, 3, 3)
    m00, m11, m22 = flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]
    # Shepperd's method: pick the largest of the four candidate denominators per rotation.
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=1)
    k = np.argmax(cand, axis=1)
    s = np.sqrt(np.maximum(cand[np.arange(len(k)), k], 1e-300)) * 2
    q = np.empty((len(k), 4))
    r = flat
    for case in range(4):
        i = k == case
        if not i.any():
            continue
        si = s[i]
        if case == 0:
            q[i] = np.stack([(r[i, 2, 1] - r[i, 1, 2]) / si, (r[i, 0, 2] - r[i, 2, 0]) / si,
                             (r[i, 1, 0] - r[i, 0, 1]) / si, 0.25 * si], axis=1)
        elif case == 1:
            q[i] = np.stack([0.25 * si, (r[i, 0, 1] + r[i, 1, 0]) / si, (r[i, 0, 2] + r[i, 2, 0]) / si,
                             (r[i, 2, 1] - r[i, 1, 2]) / si], axis=1)
        elif case == 2:
            q[i] = np.stack([(r[i, 0, 1] + r[i, 1, 0]) / si, 0.25 * si, (r[i, 1, 2] + r[i, 2, 1]) / si,
                             (r[i, 0, 2] - r[i, 2, 0]) / si], axis=1)
        else:
            q[i] = np.stack([(r[i, 0, 2] + r[i, 2, 0]) / si, (r[i, 1, 2] + r[i, 2, 1]) / si, 0.25 * si,
                             (r[i, 1, 0] - r[i, 0, 1]) / si], axis=1)
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(R.shape[:-2] + (4,))
