"""The IMU's part of a refinement: from the ``imu`` table and a first solve's poses to the IMU factor groups.

The camera-IMU rotation is the config's or estimated (:mod:`stages.refine.imu_align`); the gyro bias is
always estimated from the poses. Without samples, with the IMU disabled, or with too little rotation to
align, there are no IMU factors and the refinement is the one without an IMU.
"""

from __future__ import annotations

import logging

import numpy as np
import pyarrow as pa

from stages.refine.config import ImuConfig
from stages.refine.graph import pose_key
from stages.refine.ground_tilt import GroundTilt
from stages.refine.imu_align import ImuStream, align_camera_imu, bias_given_rotation
from stages.refine.imu_factors import ImuFactors, attitude_factors, gyro_factors

log = logging.getLogger(__name__)


def _window(stamp_ns: np.ndarray, seconds: float) -> int:
    frame_s = float(np.median(np.diff(stamp_ns))) / 1e9 if len(stamp_ns) > 1 else seconds
    return max(1, round(seconds / frame_s))


def imu_factors(imu: pa.Table | None, R_wc: np.ndarray, t: np.ndarray, stamp_ns: np.ndarray, config: ImuConfig,
                tilt: GroundTilt | None = None) -> ImuFactors | None:
    """IMU factor groups for frame rows at ``stamp_ns`` whose solved camera-to-ENU poses are ``R_wc``, ``t``
    [m] (:mod:`stages.refine.imu_factors`), or None when the IMU takes no part (reason logged). ``tilt``: those
    poses' tilt from the LiDAR's ground (:mod:`stages.refine.ground_tilt`), which corrects an estimated
    camera-IMU rotation (the alignment takes the poses' tilt: ``R_ci = R_b R_ci_aligned``)."""
    if not config.enabled or not (config.gyro or config.attitude):
        return None
    stream = ImuStream.from_table(imu) if imu is not None else None
    if stream is None or len(stream.stamp_ns) < 2 or len(stamp_ns) < 2:
        log.info("refine: no IMU samples; refining without IMU factors")
        return None
    w = _window(stamp_ns, config.align_window_s)
    if config.camera_imu_rotation is not None:
        R_ci = np.asarray(config.camera_imu_rotation, float)
        bias = bias_given_rotation(R_wc, stamp_ns, stream, R_ci, w, config.max_frame_interval_s)
        log.info("refine: camera-IMU rotation from refine.imu.camera_imu_rotation; gyro bias %s rad/s",
                 np.round(bias, 5).tolist())
    else:
        try:
            a = align_camera_imu(R_wc, stamp_ns, stream, w, config.max_frame_interval_s, config.align_gravity)
        except ValueError as exc:
            log.warning("refine: %s; refining without IMU factors", exc)
            return None
        if np.degrees(a.excitation_rad_s[0]) < config.min_excitation_deg_s:
            log.warning("refine: camera-IMU alignment: the camera turned %.2f deg/s RMS, under "
                        "refine.imu.min_excitation_deg_s %.2f; refining without IMU factors (give "
                        "refine.imu.camera_imu_rotation)", np.degrees(a.excitation_rad_s[0]),
                        config.min_excitation_deg_s)
            return None
        R_ci, bias = a.R_ci, a.bias
        log.info("refine: camera-IMU rotation estimated: %s; %s", np.round(R_ci, 4).tolist(), a.summary())
        if tilt is not None:
            # the bias stays the alignment's: it was estimated consistently with the poses' tilt
            R_ci = tilt.rotation() @ R_ci
            log.info("refine: camera-IMU rotation levelled by the LiDAR's ground (%s): %s", tilt.summary(),
                     np.round(R_ci, 4).tolist())
    if not config.estimate_bias:
        bias = np.zeros(3)
    return _factors(stream, R_wc, t, stamp_ns, R_ci, bias, config)


def relevelled(imu: pa.Table, previous: ImuFactors, tilt: GroundTilt, R_wc: np.ndarray, t: np.ndarray,
               stamp_ns: np.ndarray, config: ImuConfig) -> ImuFactors:
    """The IMU factors again with ``previous``'s camera-IMU rotation levelled by the tilt ``tilt`` that the
    poses solved with them (``R_wc``, ``t``) still have: those poses follow the AHRS through that rotation, so
    their tilt is its remaining error (``R_ci = R_b R_ci_previous``, as for the alignment)."""
    R_ci = tilt.rotation() @ previous.R_ci
    log.info("refine: camera-IMU rotation levelled again (%s): %s", tilt.summary(), np.round(R_ci, 4).tolist())
    return _factors(ImuStream.from_table(imu), R_wc, t, stamp_ns, R_ci, previous.bias, config)


def _factors(stream: ImuStream, R_wc: np.ndarray, t: np.ndarray, stamp_ns: np.ndarray, R_ci: np.ndarray,
             bias: np.ndarray, config: ImuConfig) -> ImuFactors:
    groups: dict[str, tuple[list, np.ndarray]] = {}
    sigma = np.zeros(0)
    if config.gyro:
        f, arrival, sigma = gyro_factors(R_wc, t, stamp_ns, stream, R_ci, bias, config, pose_key)
        groups["imu_gyro"] = (f, arrival)
    if config.attitude:
        groups["imu_attitude"] = attitude_factors(stamp_ns, stream, R_ci, config, pose_key)
    log.info("refine: IMU factors: %s", ", ".join(f"{k} {len(v[0])}" for k, v in groups.items()))
    return ImuFactors(groups, sigma, R_ci, bias)
