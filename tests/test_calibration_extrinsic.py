"""``orchard calibrate-extrinsic`` on the twin's calibration board recovers the true extrinsic (issue 13, item 7,
acceptance 5), and ``orchard sim-calib-board`` writes the folder it reads."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from pipeline.cli import main
from sim.params import RigParams
from sim.presets import preset

MOUNT_RPY_DEG = (1.5, -2.0, 4.0)
"""the LiDAR mounted a little askew, so that the extrinsic is not the rig's round numbers"""


@pytest.fixture(scope="module")
def board_folder(tmp_path_factory):
    """The demo twin's sensors (512x320 camera, 16 x 512 LiDAR) and a skewed LiDAR mount, 24 board poses."""
    from sim.calibration_board import write_calibration_folder

    params = preset("demo").model_copy(update={"rig": RigParams(lidar_rpy_deg=MOUNT_RPY_DEG)})
    return write_calibration_folder(params, tmp_path_factory.mktemp("calib") / "board", seed=0)


def _read(path):
    d = yaml.safe_load(path.read_text())
    return Rotation.from_quat(d["rotation_quat_xyzw"]).as_matrix(), np.array(d["translation_m"]), d


def test_calibrate_extrinsic_recovers_the_twin_extrinsic(board_folder, tmp_path, capsys):
    out = tmp_path / "extrinsic.yaml"
    assert main(["-q", "calibrate-extrinsic", str(board_folder), "--out", str(out)]) == 0
    assert "extrinsic:" in capsys.readouterr().out
    R, t, doc = _read(out)
    R_true, t_true, _ = _read(board_folder / "truth" / "extrinsic.yaml")
    # Expected error from the noise models. LiDAR: 512 firings a turn put a hole's edge between two returns
    # 2 pi d / 512 = 1.5-2.5 cm apart (d = 1.2-2.0 m from the camera); the midpoint errs uniformly over that
    # step, sigma 4-7 mm, and the ~20 edge samples of a view (3 parameters of its in-plane fit) place its holes within
    # ~2 mm, an error the view's holes share. Camera: corners from fitted marker edges, < 0.1 px at 256 px
    # focal length, < 0.3 mm at the holes: negligible. Rotation: 24 views of ~2 mm over board positions
    # spread ~0.5 m: 2 mm / (0.5 m * sqrt(24)) ~ 0.8 mrad ~ 0.05 deg per axis, so 0.2 deg (the acceptance)
    # is ~4 sigma of each axis (P(|angle| > 0.2 deg) ~ 1e-3 for three such axes). Translation: that rotation
    # error times the boards' ~1.7 m distance from the LiDAR, ~1.4 mm per axis, plus 2 mm / sqrt(24): ~1.5 mm;
    # 1 cm (the acceptance) is > 6 sigma.
    dt = np.linalg.norm(t - t_true)
    dR = np.degrees(Rotation.from_matrix(R.T @ R_true).magnitude())
    assert dt < 0.01, f"translation off by {1e3 * dt:.1f} mm"
    assert dR < 0.2, f"rotation off by {dR:.3f} deg"
    # the reported residual is what the noise model says: per hole pair ~2.5 mm per axis, ~4-5 mm in 3D
    assert 0.001 < doc["residual_rms_m"] < 0.01
    assert {"translation_m", "rotation_quat_xyzw"} <= set(doc) and len(doc["views"]) == 24


def test_the_extrinsic_maps_lidar_points_into_the_camera(board_folder, tmp_path):
    """The convention: p_cam = R p_lidar + t, checked on the rig itself (the LiDAR's origin is t)."""
    from sim.calibration_board import rig_extrinsic

    _, _, T_cl = rig_extrinsic(RigParams(lidar_rpy_deg=MOUNT_RPY_DEG))
    R_true, t_true, _ = _read(board_folder / "truth" / "extrinsic.yaml")
    T_vc, T_vl, _ = rig_extrinsic(RigParams(lidar_rpy_deg=MOUNT_RPY_DEG))
    p_vehicle = np.array([0.3, 2.0, 1.5])
    p_lidar = np.linalg.solve(T_vl, np.append(p_vehicle, 1.0))[:3]
    p_cam = np.linalg.solve(T_vc, np.append(p_vehicle, 1.0))[:3]
    assert np.allclose(R_true @ p_lidar + t_true, p_cam) and np.allclose(T_cl[:3, 3], t_true)


def test_the_twin_board_file_is_the_calibration_default(board_folder):
    """board.yaml as the twin writes it reads back as BoardSpec's default board (the two are declared apart)."""
    from stages.calibration.board import BoardSpec, load_board

    assert load_board(board_folder / "board.yaml") == BoardSpec()


def test_command_line_overrides_of_the_board(tmp_path, capsys):
    """--marker-dict names no dictionary: one line naming it, status 1."""
    from sim.calibration_board import CalibBoardParams, write_calibration_folder

    folder = write_calibration_folder(preset("tiny"), tmp_path / "b", seed=1, board=CalibBoardParams(views=1))
    rc = main(["-q", "calibrate-extrinsic", str(folder), "--out", str(tmp_path / "e.yaml"),
               "--marker-dict", "DICT_NOPE"])
    err = capsys.readouterr().err
    assert rc == 1 and "DICT_NOPE" in err and len(err.strip().splitlines()) == 1
