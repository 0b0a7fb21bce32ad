"""Ingest and georef of a real ROS 1 bag (Clearpath Husky, robot_localization test1.bag)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq

# Counts of the bag as listed in ../shared/data/README.md (and by `rosbag info`).
N_FIX, N_ODOM, N_IMU = 989, 3952, 11865


def test_ingests_every_message_and_aligns_odometry_to_gnss(husky_project):
    p = husky_project
    rc, out, err = p.cli("run", "husky")
    assert rc == 0, err
    ing = p.stage_dir("husky", "ingest")
    assert pq.read_metadata(ing / "gnss.parquet").num_rows == N_FIX
    assert pq.read_metadata(ing / "poses_fused.parquet").num_rows == N_ODOM
    assert pq.read_metadata(ing / "imu.parquet").num_rows == N_IMU
    report = json.loads((ing / "ingest_report.json").read_text())
    assert report["topics"]["gnss"]["messages"] == N_FIX
    assert report["topics"]["gnss"]["topic"] == "/fix"
    # NavSatFix at ~2.5 Hz over the 395 s recording
    assert 2.3 < report["topics"]["gnss"]["rate_hz"] < 2.7

    geo = json.loads((p.stage_dir("husky", "georef") / "georef.json").read_text())
    al = geo["alignment"]
    assert al["pairs"] > 0.95 * N_FIX
    # the residual of a good alignment is a small fraction of the area the robot covered
    assert al["residual_rms_m"] < 0.1 * al["trajectory_extent_m"]
    assert al["trajectory_extent_m"] > 100.0
    # UTM zone 19N for Cambridge, MA (lon -71.15 -> zone floor((-71.15 + 180) / 6) + 1 = 19)
    assert geo["crs_epsg"] == 32619

    poses = pq.read_table(p.stage_dir("husky", "georef") / "poses_enu.parquet")
    gnss = pq.read_table(p.stage_dir("husky", "georef") / "gnss_enu.parquet")
    assert poses.num_rows == N_ODOM and gnss.num_rows == N_FIX
    # aligned odometry and GNSS describe the same place: their horizontal centroids agree within the RMS
    c_pose = np.array([np.mean(poses["x_m"].to_numpy()), np.mean(poses["y_m"].to_numpy())])
    c_gnss = np.array([np.mean(gnss["e_m"].to_numpy()), np.mean(gnss["n_m"].to_numpy())])
    assert np.linalg.norm(c_pose - c_gnss) < al["residual_rms_m"]
