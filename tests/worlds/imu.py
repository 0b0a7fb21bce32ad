"""A drive with a headland arc and an IMU of known mounting: true camera rotations, gyro and AHRS samples.

The vehicle (x forward, y left, z up) drives straight, turns 180 deg about the vertical in ``arc_s`` and
drives back, rolling and pitching a little all along (the bounce that lets an alignment see more than the
turn axis). The camera looks left; the IMU sits at ``R_ci`` in it. The truth is integrated at 1 ms, so the
gyro samples are the exact body rate plus a constant ``bias`` and white ``noise`` per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from scipy.spatial.transform import Rotation

from stages.refine.imu_align import ImuStream

STEP_S = 1e-3
"""integration step of the truth [s]"""
R_BODY_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]).T
"""camera optical axes (x right, y down, z forward = the vehicle's left) in vehicle axes"""


@dataclass(frozen=True)
class Drive:
    """Frames ``(F,)``: ``stamp_ns``, true camera-to-ENU ``R_wc (F, 3, 3)``, centres ``C (F, 3)`` [m], and
    whether the frame lies on the arc ``on_arc``; the IMU ``imu`` (its samples), ``R_ci``, ``bias`` [rad/s],
    ``noise_rad_s`` and the sample interval ``period_s``."""

    stamp_ns: np.ndarray
    R_wc: np.ndarray
    C: np.ndarray
    on_arc: np.ndarray
    imu: ImuStream
    R_ci: np.ndarray
    bias: np.ndarray
    noise_rad_s: float
    period_s: float


def body_rate(t: np.ndarray, arc: tuple[float, float]) -> np.ndarray:
    """Vehicle-frame rate ``(N, 3)`` [rad/s]: pi over the arc (raised-cosine edges of 1 s) about z, and a
    bounce of 0.05 / 0.04 / 0.02 rad/s about x / y / z."""
    a, b = arc
    ramp = lambda x: 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))
    shape = ramp(t - a + 0.5) * ramp(b + 0.5 - t)
    yaw = np.pi / (b - a) * shape
    return np.stack([0.05 * np.sin(2 * np.pi * 0.7 * t), 0.04 * np.sin(2 * np.pi * 1.1 * t + 1.0),
                     yaw + 0.02 * np.sin(2 * np.pi * 0.3 * t)], 1)


def drive(duration_s: float = 50.0, arc: tuple[float, float] = (20.0, 30.0), frame_hz: float = 10.0,
          imu_hz: float = 200.0, noise_rad_s: float = 0.0025, bias=(0.0015, -0.001, 0.0008),
          R_ci: np.ndarray | None = None, speed_m_s: float = 1.0, seed: int = 0) -> Drive:
    """:class:`Drive` over ``duration_s`` with the arc between ``arc`` [s]."""
    rng = np.random.default_rng(seed)
    R_ci = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix() if R_ci is None else R_ci
    t = np.arange(round(duration_s / STEP_S) + 1) * STEP_S
    w = body_rate(t, arc)
    R_b = np.empty((len(t), 3, 3))
    R_b[0] = np.eye(3)
    inc = Rotation.from_rotvec(0.5 * (w[:-1] + w[1:]) * STEP_S).as_matrix()
    for k in range(len(t) - 1):
        R_b[k + 1] = R_b[k] @ inc[k]
    C_all = np.cumsum(R_b[:, :, 0] * speed_m_s * STEP_S, axis=0)
    frame = np.round(np.arange(0.0, duration_s + 1e-9, 1.0 / frame_hz) / STEP_S).astype(int)
    sample = np.round(np.arange(0.0, duration_s + 1e-9, 1.0 / imu_hz) / STEP_S).astype(int)
    R_wc = R_b[frame] @ R_BODY_CAMERA
    R_bi = R_BODY_CAMERA @ R_ci
    gyro = w[sample] @ R_bi + np.asarray(bias) + rng.normal(0.0, noise_rad_s, (len(sample), 3))
    quat = Rotation.from_matrix(R_b[sample] @ R_bi).as_quat()
    ns = lambda k: np.round(k * STEP_S * 1e9).astype(np.int64)
    tf = t[frame]
    return Drive(ns(frame), R_wc, C_all[frame], (tf > arc[0]) & (tf < arc[1]), ImuStream(ns(sample), quat, gyro),
                 R_ci, np.asarray(bias, float), noise_rad_s, 1.0 / imu_hz)


def imu_table(d: Drive) -> pa.Table:
    """The drive's samples as a ``schemas.sensors.IMU`` table (accelerations zero: unused)."""
    cols = {"stamp_ns": pa.array(d.imu.stamp_ns, pa.int64())}
    cols |= {c: d.imu.quat[:, i] for i, c in enumerate(("qx", "qy", "qz", "qw"))}
    cols |= {c: d.imu.gyro[:, i] for i, c in enumerate(("wx_rad_s", "wy_rad_s", "wz_rad_s"))}
    cols |= {c: np.zeros(len(d.imu.stamp_ns)) for c in ("ax_m_s2", "ay_m_s2", "az_m_s2")}
    return pa.table(cols)
