"""Camera-LiDAR extrinsic calibration with a board of ArUco markers and circular holes (paper 004, sec. 2.2.1).

Not a DAG stage: ``orchard calibrate-extrinsic FOLDER --out extrinsic.yaml`` runs it once per rig, and the
semantic stage reads the file it writes (``semantic.extrinsic_file``).

Convention: the result is ``T_camera_lidar``, which maps a point in LiDAR coordinates into the camera's optical
frame (x right, y down, z forward): ``p_cam = R @ p_lidar + t``. The YAML file carries it as
``translation_m: [x, y, z]`` (t) and ``rotation_quat_xyzw: [x, y, z, w]`` (R, scalar last).

Steps, one module each: :mod:`.board` (the board's geometry), :mod:`.markers` (camera pose of the board by PnP
on the marker corners), :mod:`.plane` (the board's plane in the scan), :mod:`.circles` (RANSAC circles of known
radius), :mod:`.holes` (hole centres in the scan and their correspondence with the board's holes),
:mod:`.rigid` (Kabsch without scale), :mod:`.extrinsic` (every view together), :mod:`.folder` (files).
"""

import logging

from stages.calibration.board import BoardSpec
from stages.calibration.config import CalibrationConfig

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["BoardSpec", "CalibrationConfig"]
