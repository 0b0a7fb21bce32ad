"""The camera-LiDAR extrinsic ``T_camera_lidar``: from the bag's /tf_static, else the run config or a file.

The bag's static transforms form a tree; the extrinsic is the chain from the LiDAR's frame to the camera's
(each found from its messages' header.frame_id; :mod:`stages.common.tf_tree`). Without such a chain the config's ``semantic.extrinsic`` is used, then ``semantic.extrinsic_file`` (a YAML file with
``translation_m`` and ``rotation_quat_xyzw``, as ``orchard calibrate-extrinsic`` writes it).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import yaml
from pydantic import ValidationError

from schemas.errors import ConfigError
from stages.common.lidarmap import extrinsic_matrix
from stages.common.tf_tree import camera_lidar, sensor_frame_ids
from stages.semantic.config import ExtrinsicConfig, SemanticConfig

log = logging.getLogger(__name__)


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
    T = camera_lidar(transforms, sensor_frames, camera_frame)
    if T is not None:
        return T, "tf_static"
    if config.extrinsic is not None:
        e = config.extrinsic
        return extrinsic_matrix(e.translation_m, e.rotation_quat_xyzw), "config"
    if extrinsic_file is not None:
        e = read_extrinsic_file(extrinsic_file)
        return extrinsic_matrix(e.translation_m, e.rotation_quat_xyzw), "file"
    frames = sensor_frame_ids(sensor_frames)
    raise ConfigError("semantic: no camera-LiDAR extrinsic: the bag has no /tf_static chain from the LiDAR frame "
                      f"{frames.get('lidar')!r} to the camera frame {frames.get('image') or camera_frame!r}; set "
                      "semantic.extrinsic {translation_m, rotation_quat_xyzw} or semantic.extrinsic_file in the run "
                      "config")
