"""The bag's /tf_static as a tree of frames: the rigid transform between two sensors' frames.

``T_a_b`` maps points from frame ``b`` into frame ``a``; a chain from each frame up to the tree's root gives
``T_camera_lidar = T_root_camera^-1 T_root_lidar`` (the TRANSFORMS table of :mod:`schemas.sensors`, and the
SENSOR_FRAMES table's role -> frame id of each stream's messages).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from schemas.errors import InputDataError
from stages.common.lidarmap import extrinsic_matrix


def sensor_frame_ids(sensor_frames: pa.Table | None) -> dict[str, str]:
    """Role (``image``, ``lidar``, ...) -> the frame id of its messages, from a SENSOR_FRAMES table (or none)."""
    if sensor_frames is None or not sensor_frames.num_rows:
        return {}
    return dict(zip(*(sensor_frames.column(c).to_pylist() for c in ("role", "frame_id")), strict=True))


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


def camera_lidar(transforms: pa.Table | None, sensor_frames: pa.Table | None, camera_frame: str
                 ) -> np.ndarray | None:
    """``T_camera_lidar (4, 4)`` from /tf_static for the run's image and LiDAR frames, or None without a chain."""
    frames = sensor_frame_ids(sensor_frames)
    return from_transforms(transforms, frames.get("image") or camera_frame, frames.get("lidar", ""))
