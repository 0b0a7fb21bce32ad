"""The simulated world for one (parameters, seed): orchard, traversal, camera, sensor stamps, sun.

:func:`build_world` is pure numpy (no ray casting), cheap and deterministic, so
every rendering process rebuilds the same world from the parameters and the
seed instead of receiving it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.camera import CameraModel
from sim.orchard import Orchard, build_orchard
from sim.params import SimParams
from sim.sun import sun_direction
from sim.trajectory import Trajectory, build_trajectory


@dataclass(frozen=True)
class World:
    """Everything the sensors observe, and when they observe it."""

    params: SimParams
    seed: int
    """the orchard seed: trees, wood, leaves, fruit, colours"""
    orchard: Orchard
    traj: Trajectory
    camera: CameraModel
    start_ns: int
    frame_stamps: np.ndarray
    """image exposure stamps [ns]"""
    scan_stamps: np.ndarray
    """LiDAR scan stamps [ns]"""
    sun: np.ndarray
    """unit vector towards the sun (ENU)"""
    sun_azimuth_deg: float
    sun_elevation_deg: float
    recording_seed: int
    """the drive's and the sensors' seed (``params.recording.seed``, or the orchard seed)"""

    def t(self, stamps: np.ndarray) -> np.ndarray:
        """Seconds since the start of the recording."""
        return (np.asarray(stamps, np.int64) - self.start_ns) / 1e9

    @property
    def lever_arm(self) -> np.ndarray:
        return np.asarray(self.params.rig.lever_arm_m, float)


def sample_stamps(start_ns: int, rate_hz: float, duration_s: float) -> np.ndarray:
    """Stamps ``start + round(k * 1e9 / rate)`` for every ``k`` within the duration [ns]."""
    n = int(np.floor(duration_s * rate_hz + 1e-9)) + 1
    return start_ns + np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)


def build_world(params: SimParams, seed: int) -> World:
    """Generate the orchard of ``seed`` on the recording's date and its drive, and lay out the sensor stamps."""
    orchard = build_orchard(params, seed)
    rec_seed = params.recording_seed(seed)
    traj = build_trajectory(orchard.rows, orchard.frame, orchard.terrain, params.traversal, params.rig, rec_seed,
                            params.recording)
    start = params.site.start_time_ns + params.recording.start_shift_ns
    sun, az, el = sun_direction(start, params.site.latitude_deg, params.site.longitude_deg)
    return World(params=params, seed=seed, orchard=orchard, traj=traj, camera=CameraModel.from_params(params.camera),
                 start_ns=start, frame_stamps=sample_stamps(start, params.camera.fps, traj.duration_s),
                 scan_stamps=sample_stamps(start, params.lidar.rate_hz, traj.duration_s), sun=sun,
                 sun_azimuth_deg=az, sun_elevation_deg=el, recording_seed=rec_seed)
