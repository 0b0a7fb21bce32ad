"""The georef stage on a synthetic drive with a known lever arm and known ENU truth."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from schemas import sensors
from schemas.types import matrix_to_quat
from stages.common.frames import enu_to_geodetic
from stages.georef import GeorefConfig, georef

ORIGIN = (-28.51, -50.88, 960.0)
LEVER = (0.05, -0.55, -0.30)  # antenna 55 cm above, 30 cm behind the camera (optical frame)


def _drive(n: int = 400):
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


def _tables(stamps, xyz, R, antenna_enu):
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


def test_lever_arm_makes_the_alignment_exact_and_priors_land_on_the_camera():
    stamps, xyz, R = _drive()
    antenna = xyz + np.einsum("nij,j->ni", R, np.asarray(LEVER))
    gnss, poses, index = _tables(stamps, xyz, R, antenna)
    cfg = GeorefConfig(origin_latitude_deg=ORIGIN[0], origin_longitude_deg=ORIGIN[1], origin_altitude_m=ORIGIN[2],
                       lever_arm_m=LEVER)
    out = georef(gnss, poses, index, config=cfg)
    al = out["georef"].alignment
    assert al.residual_max_m < 1e-6  # the camera track is already ENU: identity, exactly
    assert np.allclose(al.rotation_matrix, np.eye(3), atol=1e-9)
    fp = out["frame_poses"]
    prior = np.stack([fp[c].to_numpy() for c in ("prior_x_m", "prior_y_m", "prior_z_m")], 1)
    assert np.abs(prior - xyz).max() < 1e-6  # GNSS minus the rotated lever arm is the camera centre

    # ignoring the lever arm leaves a residual of the lever's size that no rigid fit removes
    wrong = georef(gnss, poses, index, config=cfg.model_copy(update={"lever_arm_m": (0.0, 0.0, 0.0)}))
    assert wrong["georef"].alignment.residual_rms_m > 0.1


def test_alignment_undoes_a_rotated_and_shifted_odometry_frame():
    stamps, xyz, R = _drive()
    antenna = xyz + np.einsum("nij,j->ni", R, np.asarray(LEVER))
    yaw = np.radians(37.0)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    shift = np.array([105.0, -42.0, 3.0])
    # the recording's world frame is ENU rotated by -yaw and shifted: x_src = Rz^T (x_enu - shift)
    src_xyz = (xyz - shift) @ Rz
    src_R = np.einsum("ij,njk->nik", Rz.T, R)
    gnss, poses, index = _tables(stamps, src_xyz, src_R, antenna)
    cfg = GeorefConfig(origin_latitude_deg=ORIGIN[0], origin_longitude_deg=ORIGIN[1], origin_altitude_m=ORIGIN[2],
                       lever_arm_m=LEVER)
    out = georef(gnss, poses, index, config=cfg)
    assert out["georef"].alignment.yaw_deg == pytest.approx(37.0, abs=1e-6)
    fp = out["frame_poses"]
    got = np.stack([fp[c].to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    assert np.abs(got - xyz).max() < 1e-6


def test_bad_fixes_are_dropped_with_reasons():
    stamps, xyz, R = _drive(50)
    gnss, poses, index = _tables(stamps, xyz, R, xyz)
    status = gnss["status"].to_numpy().copy()
    status[[3, 4]] = -1
    lat = gnss["latitude_deg"].to_numpy().copy()
    lat[7] = np.nan
    gnss = gnss.set_column(gnss.schema.get_field_index("status"), "status", pa.array(status, pa.int8()))
    gnss = gnss.set_column(gnss.schema.get_field_index("latitude_deg"), "latitude_deg", pa.array(lat))
    out = georef(gnss, poses, index, config=GeorefConfig())
    assert out["georef"].fixes.model_dump() == {"total": 50, "used": 47, "rejected": {"nan": 1, "status": 2}}
    reasons = out["gnss_enu"]["reject_reason"].to_pylist()
    assert reasons[3] == reasons[4] == "status" and reasons[7] == "nan"
