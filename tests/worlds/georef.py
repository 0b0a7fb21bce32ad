"""A U-shaped drive with a known lever arm and ENU truth, as the georef stage's input tables."""

from __future__ import annotations

import numpy as np

from schemas import sensors
from schemas.types import matrix_to_quat
from stages.common.frames import enu_to_geodetic

ORIGIN = (-28.51, -50.88, 960.0)
LEVER = (0.05, -0.55, -0.30)  # antenna 55 cm above, 30 cm behind the camera (optical frame)


def drive(n: int = 400):
    """A U-shaped drive at 1.4 m/s with the camera looking sideways (optical z to the left of travel)."""
    t = np.arange(n) * 0.2
    s = np.linspace(0, np.pi, n)
    xyz = np.stack([20 * np.sin(s), -10 * np.cos(s) + 10, np.full(n, 1.6)], 1)
    heading = np.arctan2(np.gradient(xyz[:, 1]), np.gradient(xyz[:, 0]))
    R = np.empty((n, 3, 3))
    for i, h in enumerate(heading):
        fwd = np.array([np.cos(h), np.sin(h), 0.0])
        left = np.array([-np.sin(h), np.cos(h), 0.0])
        z = left  # optical axis looks left of travel
        y = np.array([0.0, 0.0, -1.0])  # image down = world down
        x = np.cross(y, z)
        R[i] = np.stack([x, y, z], 1)
        assert np.allclose(x, fwd)
    stamps = (1_741_000_000 * 10**9 + t * 1e9).astype(np.int64)
    return stamps, xyz, R


def georef_tables(stamps, xyz, R, antenna_enu):
    q = matrix_to_quat(R)
    poses = sensors.POSES.table({"stamp_ns": stamps, "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2],
                                 "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
    llh = enu_to_geodetic(antenna_enu, ORIGIN)
    n = len(stamps)
    gnss = sensors.GNSS.table({"stamp_ns": stamps, "latitude_deg": llh[:, 0], "longitude_deg": llh[:, 1],
                               "altitude_m": llh[:, 2], "status": np.full(n, 2, np.int8),
                               "service": np.ones(n, np.uint16), "covariance_m2": [[1e-4] * 9] * n,
                               "covariance_type": np.full(n, 2, np.int8)})
    index = sensors.FRAME_INDEX.table({"frame_id": np.arange(n), "stamp_ns": stamps, "pose_index": np.arange(n),
                                       "pose_dt_ns": np.zeros(n, np.int64), "has_pose": np.ones(n, bool)})
    return gnss, poses, index
