"""The camera-LiDAR extrinsic: the /tf_static chain wins, then the run config, then the extrinsic file; none is
a one-line error naming both frames and the config keys."""

from __future__ import annotations

import numpy as np
import pytest

from schemas import sensors
from schemas.errors import ConfigError
from schemas.types import matrix_to_quat
from stages.common.lidarmap import extrinsic_matrix
from stages.semantic.config import ExtrinsicConfig, SemanticConfig
from stages.semantic.extrinsic import resolve_extrinsic


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    R = np.eye(3)
    i, j = [k for k in range(3) if k != axis]
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _tf_table(pairs: dict[str, np.ndarray]) -> sensors.pa.Table:
    cols = {k: [] for k in sensors.TRANSFORMS.names}
    for child, T in pairs.items():
        q = matrix_to_quat(T[None, :3, :3])[0]
        for k, v in zip(sensors.TRANSFORMS.names, (0, "base_link", child, *T[:3, 3], *q), strict=True):
            cols[k].append(v)
    return sensors.TRANSFORMS.table(cols)


FRAMES = sensors.SENSOR_FRAMES.table({"role": ["image", "lidar"], "frame_id": ["cam", "lidar"]})
T_BC = _T(_rot(0, -93.0), [0.0, 0.15, 1.75])
T_BL = _T(_rot(2, 10.0), [0.25, 0.0, 1.9])


def test_the_tf_static_chain_gives_inverse_of_camera_times_lidar():
    T, source = resolve_extrinsic(_tf_table({"cam": T_BC, "lidar": T_BL}), FRAMES, "cam", SemanticConfig(), None)
    assert source == "tf_static"
    assert np.allclose(T, np.linalg.inv(T_BC) @ T_BL, atol=1e-12)
    # a LiDAR point at the LiDAR origin lands at the LiDAR's position seen from the camera
    assert np.allclose(T[:3, 3], (np.linalg.inv(T_BC) @ np.r_[T_BL[:3, 3], 1.0])[:3], atol=1e-12)


def test_config_then_file_when_the_bag_has_no_chain(tmp_path):
    e = ExtrinsicConfig(translation_m=(0.1, -0.2, 0.3), rotation_quat_xyzw=(0.0, 0.0, 0.0, 1.0))
    T, source = resolve_extrinsic(sensors.TRANSFORMS.empty(), FRAMES, "cam", SemanticConfig(extrinsic=e), None)
    assert source == "config" and np.allclose(T, extrinsic_matrix((0.1, -0.2, 0.3), (0, 0, 0, 1)))
    f = tmp_path / "extrinsic.yaml"
    f.write_text("translation_m: [0.5, 0.0, 0.0]\nrotation_quat_xyzw: [0.0, 0.0, 0.7071068, 0.7071068]\n")
    T, source = resolve_extrinsic(_tf_table({"cam": T_BC}), FRAMES, "cam", SemanticConfig(), f)
    assert source == "file" and np.allclose(T[:3, :3], _rot(2, 90.0), atol=1e-6)


def test_no_extrinsic_anywhere_is_one_line_naming_the_frames_and_keys(tmp_path):
    with pytest.raises(ConfigError) as e:
        resolve_extrinsic(None, FRAMES, "cam", SemanticConfig(), None)
    msg = str(e.value)
    assert "\n" not in msg and "'lidar'" in msg and "'cam'" in msg and "semantic.extrinsic_file" in msg
    bad = tmp_path / "bad.yaml"
    bad.write_text("translation_m: [0.5, 0.0]\n")
    with pytest.raises(ConfigError, match="bad.yaml.*translation_m"):
        resolve_extrinsic(None, FRAMES, "cam", SemanticConfig(), bad)
