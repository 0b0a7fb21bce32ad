"""The georef stage on a synthetic drive with a known lever arm and known ENU truth."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from stages.georef import GeorefConfig, georef
from tests.worlds.georef import LEVER, ORIGIN, drive, georef_tables


def test_lever_arm_makes_the_alignment_exact_and_priors_land_on_the_camera():
    stamps, xyz, R = drive()
    antenna = xyz + np.einsum("nij,j->ni", R, np.asarray(LEVER))
    gnss, poses, index = georef_tables(stamps, xyz, R, antenna)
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
    stamps, xyz, R = drive()
    antenna = xyz + np.einsum("nij,j->ni", R, np.asarray(LEVER))
    yaw = np.radians(37.0)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    shift = np.array([105.0, -42.0, 3.0])
    # the recording's world frame is ENU rotated by -yaw and shifted: x_src = Rz^T (x_enu - shift)
    src_xyz = (xyz - shift) @ Rz
    src_R = np.einsum("ij,njk->nik", Rz.T, R)
    gnss, poses, index = georef_tables(stamps, src_xyz, src_R, antenna)
    cfg = GeorefConfig(origin_latitude_deg=ORIGIN[0], origin_longitude_deg=ORIGIN[1], origin_altitude_m=ORIGIN[2],
                       lever_arm_m=LEVER)
    out = georef(gnss, poses, index, config=cfg)
    assert out["georef"].alignment.yaw_deg == pytest.approx(37.0, abs=1e-6)
    fp = out["frame_poses"]
    got = np.stack([fp[c].to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    assert np.abs(got - xyz).max() < 1e-6


def test_bad_fixes_are_dropped_with_reasons():
    stamps, xyz, R = drive(50)
    gnss, poses, index = georef_tables(stamps, xyz, R, xyz)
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
