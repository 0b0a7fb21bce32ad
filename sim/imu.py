"""IMU samples consistent with the true motion: angular rate and specific force in the IMU frame.

The IMU sits in the camera housing (axes: x along the optical axis, y left, z
up). Rates and accelerations are central differences of the smooth true pose
(step 1 ms), so they agree with the camera and LiDAR poses; constant biases
and white noise are added. The orientation output is the true IMU-to-ENU
rotation with a slowly varying error (an AHRS filter's output).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sim.params import ImuParams, SiteParams
from sim.rng import stream
from sim.smooth import smooth_signal
from sim.trajectory import Trajectory

DIFF_STEP_S = 1e-3
"""central-difference step for rates and accelerations [s]"""


def normal_gravity(latitude_deg: float, height_m: float) -> float:
    """WGS84 normal gravity (Somigliana) with the free-air height correction [m/s^2]."""
    s2 = math.sin(math.radians(latitude_deg)) ** 2
    g0 = 9.7803253359 * (1 + 0.00193185265241 * s2) / math.sqrt(1 - 0.00669437999013 * s2)
    return g0 - 3.086e-6 * height_m


@dataclass(frozen=True)
class ImuSamples:
    """``stamp_ns (N,)``, orientation quaternion ``(N, 4)`` (x, y, z, w), gyro ``(N, 3)`` [rad/s], accel [m/s^2]."""

    stamp_ns: np.ndarray
    quat: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    orientation_var: np.ndarray
    gyro_var: float
    accel_var: float


def simulate_imu(traj: Trajectory, p: ImuParams, site: SiteParams, start_ns: int, seed: int,
                 chunk: int = 20_000) -> ImuSamples:
    """Samples at ``p.rate_hz`` over the recording."""
    period = int(round(1e9 / p.rate_hz))
    stamps = start_ns + period * np.arange(int(traj.duration_s * 1e9 // period) + 1, dtype=np.int64)
    t = (stamps - start_ns) / 1e9
    g = normal_gravity(site.latitude_deg, site.altitude_m)
    h = DIFF_STEP_S
    gyro = np.empty((len(t), 3))
    acc = np.empty((len(t), 3))
    quat = np.empty((len(t), 4))
    rng = stream(seed, "imu")
    err = smooth_signal(rng, np.radians([p.orientation_error_deg[0]] * 2 + [p.orientation_error_deg[1]]),
                        (10.0, 120.0))
    for a in range(0, len(t), chunk):
        tt = t[a:a + chunk]
        Tm, T0, Tp = traj.imu(tt - h), traj.imu(tt), traj.imu(tt + h)
        R0 = T0[:, :3, :3]
        rel = np.einsum("nji,njk->nik", Tm[:, :3, :3], Tp[:, :3, :3])
        gyro[a:a + chunk] = Rotation.from_matrix(rel).as_rotvec() / (2 * h)
        a_w = (Tp[:, :3, 3] - 2 * T0[:, :3, 3] + Tm[:, :3, 3]) / h ** 2
        f_w = a_w + np.array([0.0, 0.0, g])
        acc[a:a + chunk] = np.einsum("nji,nj->ni", R0, f_w)
        quat[a:a + chunk] = (Rotation.from_rotvec(err(tt)) * Rotation.from_matrix(R0)).as_quat()
    gyro += rng.normal(0, p.gyro_bias_rad_s, 3) + rng.normal(0, p.gyro_noise_rad_s, gyro.shape)
    acc += rng.normal(0, p.accel_bias_m_s2, 3) + rng.normal(0, p.accel_noise_m_s2, acc.shape)
    quat *= np.where(quat[:, 3:4] < 0, -1.0, 1.0)
    ov = np.radians([p.orientation_error_deg[0]] * 2 + [p.orientation_error_deg[1]]) ** 2
    return ImuSamples(stamp_ns=stamps, quat=quat, gyro=gyro, accel=acc, orientation_var=ov,
                      gyro_var=p.gyro_noise_rad_s ** 2, accel_var=p.accel_noise_m_s2 ** 2)
