"""The camera-LiDAR extrinsic ``T_camera_lidar``: from the bag's /tf_static, else the run config or a file.

The bag's static transforms form a tree; the extrinsic is the chain from the LiDAR's frame to the camera's
(each found from its messages' header.frame_id), ``T_camera_lidar = T_root_camera^-1 T_root_lidar``. Without
such a chain the config's ``semantic.extrinsic`` is used, then ``semantic.extrinsic_file`` (a YAML file with
``translation_m`` and ``rotation_quat_xyzw``, as ``orchard calibrate-extrinsic`` writes it).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import yaml
from pydantic import ValidationError

from schemas.errors import ConfigError, InputDataError
from stages.common.lidarmap import extrinsic_matrix
from stages.semantic.config import ExtrinsicConfig, SemanticConfig

log = logging.getLogger(__name__)


def _to_root(frame: str, parent_of: dict[str, tuple[str, np.ndarray]]) -> tuple[str, np.ndarray]:
    """The root of ``frame``'s chain and ``T_root_frame``."""
    T = np.eye(4)
    seen = {frame}
    while frame in parent_of:
        parent, T_pc = parent_of[frame]
        T = T_pc @ T
        frame = parent
        if frame in seen:
            raise InputDataError(f"/tf_static: the transforms form a cycle through frame {frame!r}")
        seen.add(frame)
    return frame, T


def from_transforms(transforms: pa.Table, camera_frame: str, lidar_frame: str) -> np.ndarray | None:
    """``T_camera_lidar`` from the TRANSFORMS table, or None when the two frames are not in one tree."""
    if transforms is None or not transforms.num_rows or not camera_frame or not lidar_frame:
        return None
    c = transforms.to_pydict()
    parent_of = {}
    for i, child in enumerate(c["child_frame"]):
        parent_of[child] = (c["parent_frame"][i], extrinsic_matrix([c["x_m"][i], c["y_m"][i], c["z_m"][i]],
                                                                   [c["qx"][i], c["qy"][i], c["qz"][i], c["qw"][i]]))
    root_c, T_rc = _to_root(camera_frame, parent_of)
    root_l, T_rl = _to_root(lidar_frame, parent_of)
    if root_c != root_l:
        return None
    return np.linalg.inv(T_rc) @ T_rl


def read_extrinsic_file(path: Path) -> ExtrinsicConfig:
    """The extrinsic in a YAML file with ``translation_m`` and ``rotation_quat_xyzw``."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the extrinsic file (semantic.extrinsic_file): {exc}") from None
    try:
        return ExtrinsicConfig.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ConfigError(f"{path}: field {'.'.join(map(str, err['loc'])) or '-'}: {err['msg']} (needs translation_m "
                          "[x, y, z] in m and rotation_quat_xyzw [x, y, z, w])") from None


def resolve_extrinsic(transforms: pa.Table | None, sensor_frames: pa.Table | None, camera_frame: str,
                      config: SemanticConfig, extrinsic_file: Path | None) -> tuple[np.ndarray, str]:
    """``T_camera_lidar (4, 4)`` and where it came from: ``tf_static``, ``config`` or ``file``."""
    frames = dict(zip(*(sensor_frames.column(c).to_pylist() for c in ("role", "frame_id")))) if (
        sensor_frames is not None and sensor_frames.num_rows) else {}
    T = from_transforms(transforms, frames.get("image") or camera_frame, frames.get("lidar", ""))
    if T is not None:
        return T, "tf_static"
    if config.extrinsic is not None:
        e = config.extrinsic
        return extrinsic_matrix(e.translation_m, e.rotation_quat_xyzw), "config"
    if extrinsic_file is not None:
        e = read_extrinsic_file(extrinsic_file)
        return extrinsic_matrix(e.translation_m, e.rotation_quat_xyzw), "file"
    raise ConfigError("semantic: no camera-LiDAR extrinsic: the bag has no /tf_static chain from the LiDAR frame "
                      f"{frames.get('lidar')!r} to the camera frame {frames.get('image') or camera_frame!r}; set "
                      "semantic.extrinsic {translation_m, rotation_quat_xyzw} or semantic.extrinsic_file in the run "
                      "config")
