"""The poses' tilt from the LiDAR's ground (stages.refine.ground_tilt) on a world with a known answer.

A side-looking camera with a LiDAR on its mast drives two straight passes the two ways over a sloped plane. The
poses it is given are the true ones turned by a known rotation in camera axes, ``R_wc R_b``; the ground must
give back ``R_b``'s two level components and the terrain's slopes, whatever the slope.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from schemas.sensors import LIDAR
from schemas.table import TableRef
from stages.common.poses import Poses
from stages.refine.config import GroundTiltConfig
from stages.refine.ground_tilt import ground_tilt, scan_slopes

# camera optical axes in the vehicle's (x forward, y left, z up) when looking left: x_c = x, y_c = -z, z_c = y
R_VC = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
T_CL = np.eye(4)
T_CL[:3, :3] = R_VC.T  # LiDAR axes = the vehicle's
T_CL[:3, 3] = R_VC.T @ np.array([0.25, 0.0, 0.6])  # the LiDAR 0.6 m above the camera
# float32 coordinates (the LIDAR table's) carry ~1e-6 m at 10 m: ~1e-7 rad on the band's 2.5 m lever; 100x margin
TOL_RAD = 1e-5


def _world(tmp_path, slope_across_deg: float, slope_along_deg: float, ways: tuple[int, ...] = (1, -1)):
    """Scans at 10 Hz of passes along x at 1 m/s over ``z = a x + b y`` (camera 1.3 m up): the LIDAR table and
    the true camera poses at 30 Hz."""
    a, b = np.tan(np.radians(slope_along_deg)), np.tan(np.radians(slope_across_deg))
    poses_R, poses_c, stamps = [], [], []
    scan_rows = []
    scan = 0
    t0 = 0
    for p, way in enumerate(ways):
        y0 = 3.5 * p
        for k in range(int(30 * 20)):  # 20 s each pass
            s = t0 + int(k * 1e9 / 30)
            x = (k / 30.0) if way > 0 else 20.0 - k / 30.0
            yaw = 0.0 if way > 0 else np.pi
            R_wv = Rotation.from_euler("z", yaw).as_matrix()
            c = np.array([x, y0, a * x + b * y0 + 1.3])
            poses_R.append(R_wv @ R_VC)
            poses_c.append(c)
            stamps.append(s)
            if k % 3 == 0 and 15 <= k < 585:
                scan_rows.append(_scan(scan, s, R_wv @ R_VC, c, a, b))
                scan += 1
        t0 += int(25e9)
    cols = {k: np.concatenate([r[k] for r in scan_rows]) for k in scan_rows[0]}
    path = tmp_path / "lidar.parquet"
    pq.write_table(LIDAR.table(cols, where="test lidar"), path, row_group_size=10 * len(scan_rows[0]["scan_id"]))
    return TableRef(str(path), LIDAR), np.array(poses_R), np.array(poses_c), np.array(stamps, np.int64)


def _scan(scan: int, stamp: int, R_wc: np.ndarray, c: np.ndarray, a: float, b: float) -> dict:
    """One scan's returns: a grid on the ground beside the vehicle (both sides), in the LiDAR's frame."""
    R_wl = R_wc @ T_CL[:3, :3]
    o = R_wc @ T_CL[:3, 3] + c
    along, across = np.meshgrid(np.linspace(-3.5, 3.5, 8), np.r_[np.linspace(-8.5, -3.0, 6), np.linspace(3.0, 8.5, 6)])
    fwd = R_wl[:, 0] * np.array([1, 1, 0])
    fwd /= np.linalg.norm(fwd)
    left = np.array([-fwd[1], fwd[0], 0.0])
    xy = o[:2] + along.ravel()[:, None] * fwd[:2] + across.ravel()[:, None] * left[:2]
    w = np.c_[xy, a * xy[:, 0] + b * xy[:, 1]]
    p = (w - o) @ R_wl  # world -> LiDAR: R_wl^T (w - o)
    n = len(p)
    return {"scan_id": np.full(n, scan, np.int32), "stamp_ns": np.full(n, stamp, np.int64),
            "x_m": p[:, 0].astype(np.float32), "y_m": p[:, 1].astype(np.float32), "z_m": p[:, 2].astype(np.float32),
            "intensity": np.full(n, np.nan, np.float32)}


def _config() -> GroundTiltConfig:
    return GroundTiltConfig(min_scans=20, min_points=20)


@pytest.mark.parametrize("across, along", [(0.0, 0.0), (1.5, -0.7)])
def test_the_ground_gives_back_the_poses_tilt_and_the_terrain(tmp_path, across, along):
    lidar, R, c, stamps = _world(tmp_path, across, along)
    roll, pitch = np.radians(0.4), np.radians(-0.25)
    # the bias in camera axes: about the driving direction (camera x) and the left axis (camera z, looking left)
    R_b = Rotation.from_rotvec(roll * np.array([1.0, 0, 0]) + pitch * np.array([0, 0, 1.0])).as_matrix()
    poses = Poses.from_arrays(R @ R_b, c, np.arange(len(c)), stamps)
    tilt = ground_tilt(scan_slopes(lidar, poses, T_CL, _config()), _config())
    assert tilt is not None
    assert tilt.roll_rad == pytest.approx(roll, abs=TOL_RAD)
    assert tilt.pitch_rad == pytest.approx(pitch, abs=TOL_RAD)
    # the terrain's slopes as the first way's vehicle sees them: rise to the left, rise ahead
    assert tilt.terrain_rad[0] == pytest.approx(np.radians(across), abs=TOL_RAD)
    assert tilt.terrain_rad[1] == pytest.approx(np.radians(along), abs=TOL_RAD)
    assert np.abs(tilt.rotation() - R_b).max() < TOL_RAD
    # the true poses have no tilt
    level = ground_tilt(scan_slopes(lidar, Poses.from_arrays(R, c, np.arange(len(c)), stamps), T_CL, _config()),
                        _config())
    assert abs(level.roll_rad) < TOL_RAD and abs(level.pitch_rad) < TOL_RAD


def test_one_way_only_gives_no_tilt(tmp_path):
    # a slope and a tilt cannot be told apart from passes driven one way
    lidar, R, c, stamps = _world(tmp_path, 1.0, 0.0, ways=(1,))
    poses = Poses.from_arrays(R, c, np.arange(len(c)), stamps)
    assert ground_tilt(scan_slopes(lidar, poses, T_CL, _config()), _config()) is None


def test_a_tilt_beyond_the_trusted_bound_gives_no_tilt(tmp_path):
    lidar, R, c, stamps = _world(tmp_path, 0.0, 0.0)

    def measured(deg: float, bound: float):
        R_b = Rotation.from_rotvec(np.radians(deg) * np.array([1.0, 0, 0])).as_matrix()
        slopes = scan_slopes(lidar, Poses.from_arrays(R @ R_b, c, np.arange(len(c)), stamps), T_CL, _config())
        return ground_tilt(slopes, _config().model_copy(update={"max_correction_deg": bound}))

    assert measured(4.5, 5.0).roll_rad == pytest.approx(np.radians(4.5), abs=TOL_RAD)
    assert measured(4.5, 4.0) is None  # beyond max_correction_deg: not trusted (warned)
