"""IMU factors of the refinement graph: the gyro's rotation between consecutive frames, and the AHRS's
gravity direction as a roll/pitch prior.

Gyro factor: ``BetweenFactorPose3`` from frame row ``i`` to ``i + 1`` whose rotation is the bias-corrected
gyro integral over the interval in camera axes (``R_ci dR_imu R_ci^T``) and whose translation sigma is
:data:`FREE_TRANSLATION_M` (the factor says nothing of it). Its rotation sigma per axis over an interval of
``T`` seconds, from ``n = T / dt`` samples of white rate noise ``sigma_g`` [rad/s] each held ``dt`` [s], and a
bias left uncertain by ``sigma_b`` [rad/s] after the alignment:

    sigma^2 = n (sigma_g dt)^2 + (sigma_b T)^2 = sigma_g^2 dt T + sigma_b^2 T^2

(the twins' IMU at 200 Hz, 12 fps: 5.1e-5 rad of noise and 1.25e-4 rad of a 0.0015 rad/s bias per frame:
0.008 deg, forty times tighter than the fused poses' 0.3 deg). A constant bias turns an arc's integrated
rotation linearly; held at both ends by observed frames, the solve spreads that evenly over the arc's
factors, which is what the bias term in each factor's sigma allows for.

Attitude factor: ``AttitudeFactorPose3`` holding the camera's ENU up direction at the AHRS's (``R_ci`` times
the IMU's up), with the AHRS's roll/pitch sigma, optionally widened by ``sqrt(correlation / frame
interval)`` for an error that varies slowly (the frames within one correlation time then carry one
measurement's information; ``refine.imu.attitude_correlation_s`` says why the default is 0). Yaw is left out: the AHRS's 1.5 deg heading is no
better than the landmarks' and GNSS's, and a field AHRS's heading comes from a magnetometer.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from stages.refine.config import ImuConfig
from stages.refine.imu_align import ImuStream, gyro_orientation

FREE_TRANSLATION_M = 1e3
"""translation sigma of a gyro factor [m]: a million times the between factors' variance, i.e. none"""


@dataclass(frozen=True)
class ImuFactors:
    """Factor groups ``{kind: (factors, arrival rows)}`` for :func:`stages.refine.graph.assemble`, the
    rotation sigma of each gyro factor [rad], and what they were built with."""

    groups: dict[str, tuple[list, np.ndarray]]
    gyro_sigma_rad: np.ndarray
    R_ci: np.ndarray
    """the camera-IMU rotation they were built with"""
    bias: np.ndarray
    """... and the gyro bias [rad/s]"""


def gyro_sigma(T: np.ndarray, period_s: float, config: ImuConfig) -> np.ndarray:
    """Rotation sigma [rad] of a gyro integral over ``T`` [s] (module docstring)."""
    return np.sqrt(config.gyro_noise_rad_s ** 2 * period_s * T + (config.gyro_bias_sigma_rad_s * T) ** 2)


def _covered(imu: ImuStream, stamp_ns: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Whether the interval from each stamp to the next ``(F - 1,)`` holds no IMU sample gap over ``max_gap_s``."""
    gap = np.flatnonzero(np.diff(imu.stamp_ns) > max_gap_s * 1e9)
    a = np.searchsorted(imu.stamp_ns[gap + 1], stamp_ns[:-1], side="right")  # gaps ending at or before the start
    b = np.searchsorted(imu.stamp_ns[gap], stamp_ns[1:], side="left")  # gaps starting before the end
    return b <= a


def gyro_factors(R_wc: np.ndarray, t: np.ndarray, stamp_ns: np.ndarray, imu: ImuStream, R_ci: np.ndarray,
                 bias: np.ndarray, config: ImuConfig, key) -> tuple[list, np.ndarray, np.ndarray]:
    """Gyro factors between consecutive frame rows (poses ``R_wc``, ``t``, at ``stamp_ns``) whose interval the
    IMU covers without a gap; their arrival rows and rotation sigmas [rad]. ``key(i)``: pose key of row ``i``."""
    G, inside = gyro_orientation(imu, stamp_ns, bias)
    T = np.diff(stamp_ns) / 1e9
    ok = np.flatnonzero(inside[:-1] & inside[1:] & (T > 0) & _covered(imu, stamp_ns, config.max_sample_gap_s))
    rel = R_ci @ np.einsum("nji,njk->nik", G[ok], G[ok + 1]) @ R_ci.T
    trel = np.einsum("nji,nj->ni", R_wc[ok], t[ok + 1] - t[ok])
    sigma = gyro_sigma(T[ok], imu.period_s, config)
    factors = [gtsam.BetweenFactorPose3(key(i), key(i + 1), gtsam.Pose3(gtsam.Rot3(r), tr),
                                        gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, s),
                                                                               np.full(3, FREE_TRANSLATION_M)]))
               for i, r, tr, s in zip(ok.tolist(), rel, trel, sigma.tolist())]
    return factors, ok + 1, sigma


def attitude_factors(stamp_ns: np.ndarray, imu: ImuStream, R_ci: np.ndarray, config: ImuConfig, key
                     ) -> tuple[list, np.ndarray]:
    """One roll/pitch factor per frame row whose nearest IMU sample has an orientation (module docstring),
    under a Huber loss."""
    up, known = imu.up(stamp_ns)
    up = up @ R_ci.T  # in camera axes
    rows = np.flatnonzero(known)
    frame_s = float(np.median(np.diff(stamp_ns))) / 1e9 if len(stamp_ns) > 1 else 1.0
    sigma = np.radians(config.attitude_sigma_deg) * np.sqrt(max(1.0, config.attitude_correlation_s / frame_s))
    noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(config.attitude_huber_k),
                                           gtsam.noiseModel.Isotropic.Sigma(2, sigma))
    nref = gtsam.Unit3(np.array([0.0, 0.0, 1.0]))
    return [gtsam.AttitudeFactorPose3(key(i), nref, noise, gtsam.Unit3(up[i])) for i in rows.tolist()], rows
