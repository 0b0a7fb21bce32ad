"""Ingest and georef of a real ROS 1 bag (Clearpath Husky, robot_localization test1.bag)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

pytestmark = pytest.mark.slow  # the real Husky bag through ingest and georef (the CLI)

# Counts of the bag as listed in ../shared/data/README.md (and by `rosbag info`).
N_FIX, N_ODOM, N_IMU = 989, 3952, 11865

RESIDUAL_RMS_M = 7.15
"""the inlier RMS of the yaw-only SE(3) alignment of the bag's wheel odometry to its fixes, as measured (the
odometry drifts over the 448 m, 395 s drive; 813 of 989 pairs are inliers)"""
RESIDUAL_BOUND_M = 1.25 * RESIDUAL_RMS_M
"""8.94 m: the measured RMS plus 25 % for legitimate changes to the fit (inlier rule, pairing). An alignment
off by an offset d moves every residual by d; the inlier residuals average to ~0 (the fit's translation is
their centroid difference; measured: 0.3 m), so the RMS grows to about sqrt(7.15^2 + d^2): the bound fails
any offset beyond sqrt(8.94^2 - 7.15^2) = 5.4 m, a 10 m one (12.3 m) with room. The extent (162 m) is no
bar: 10 % of it, 16 m, passed a 10 m misalignment."""


def _run(root: Path, stage: str) -> Path:
    return root / "data" / "artifacts" / "husky" / stage


def _alignment_residuals(root: Path, fix_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``(N, 3)`` aligned pose minus GNSS fix [m, ENU] at every used fix, the fixes moved by ``fix_offset_m``
    after georef; the aligned positions linearly interpolated to the fix stamps (the lever arm is zero)."""
    poses = pq.read_table(_run(root, "georef") / "poses_enu.parquet")
    gnss = pq.read_table(_run(root, "georef") / "gnss_enu.parquet")
    used = gnss["used"].to_numpy(zero_copy_only=False)
    p_stamp, g_stamp = poses["stamp_ns"].to_numpy(), gnss["stamp_ns"].to_numpy()[used]
    assert p_stamp[0] <= g_stamp.min() and g_stamp.max() <= p_stamp[-1]
    t, q = (p_stamp - p_stamp[0]).astype(float), (g_stamp - p_stamp[0]).astype(float)
    pose = np.stack([np.interp(q, t, poses[c].to_numpy()) for c in ("x_m", "y_m", "z_m")], 1)
    fix = np.stack([gnss[c].to_numpy()[used] for c in ("e_m", "n_m", "u_m")], 1) + np.asarray(fix_offset_m)
    return pose - fix


def _inlier_rms(residuals: np.ndarray, n_inliers: int) -> float:
    """RMS of the ``n_inliers`` smallest residual norms: georef's inliers are the pairs under a threshold."""
    return float(np.sqrt(np.mean(np.sort(np.linalg.norm(residuals, axis=1))[:n_inliers] ** 2)))


def test_ingests_every_message_and_aligns_odometry_to_gnss(husky_run):
    ing = _run(husky_run, "ingest")
    assert pq.read_metadata(ing / "gnss.parquet").num_rows == N_FIX
    assert pq.read_metadata(ing / "poses_fused.parquet").num_rows == N_ODOM
    assert pq.read_metadata(ing / "imu.parquet").num_rows == N_IMU
    report = json.loads((ing / "ingest_report.json").read_text())
    assert report["topics"]["gnss"]["messages"] == N_FIX
    assert report["topics"]["gnss"]["topic"] == "/fix"
    # NavSatFix at ~2.5 Hz over the 395 s recording
    assert 2.3 < report["topics"]["gnss"]["rate_hz"] < 2.7

    geo = json.loads((_run(husky_run, "georef") / "georef.json").read_text())
    al = geo["alignment"]
    assert al["pairs"] > 0.95 * N_FIX
    assert al["residual_rms_m"] < RESIDUAL_BOUND_M
    assert al["trajectory_extent_m"] > 100.0
    # UTM zone 19N for Cambridge, MA (lon -71.15 -> zone floor((-71.15 + 180) / 6) + 1 = 19)
    assert geo["crs_epsg"] == 32619

    poses = pq.read_table(_run(husky_run, "georef") / "poses_enu.parquet")
    gnss = pq.read_table(_run(husky_run, "georef") / "gnss_enu.parquet")
    assert poses.num_rows == N_ODOM and gnss.num_rows == N_FIX
    # aligned odometry and GNSS describe the same place: their horizontal centroids agree within the RMS
    c_pose = np.array([np.mean(poses["x_m"].to_numpy()), np.mean(poses["y_m"].to_numpy())])
    c_gnss = np.array([np.mean(gnss["e_m"].to_numpy()), np.mean(gnss["n_m"].to_numpy())])
    assert np.linalg.norm(c_pose - c_gnss) < al["residual_rms_m"]


def test_residual_bound_fails_a_10_m_misalignment(husky_run):
    """Fixes moved 10 m after georef, in any of 8 horizontal directions, leave a residual above the bound."""
    al = json.loads((_run(husky_run, "georef") / "georef.json").read_text())["alignment"]
    r = _alignment_residuals(husky_run)
    # the recomputation is georef's own: the same pairs and, over its inliers, the same RMS
    assert len(r) == al["pairs"]
    assert _inlier_rms(r, al["inliers"]) == pytest.approx(al["residual_rms_m"], rel=1e-9)
    assert _inlier_rms(r, al["inliers"]) < RESIDUAL_BOUND_M
    for azimuth in np.radians(np.arange(0, 360, 45)):
        offset = 10.0 * np.array([np.sin(azimuth), np.cos(azimuth), 0.0])
        # the inliers chosen again among the moved residuals (the n smallest): the kindest choice for the fit
        assert _inlier_rms(_alignment_residuals(husky_run, offset), al["inliers"]) > RESIDUAL_BOUND_M
