"""Small ROS 1 / ROS 2 bags with known content for the ingest tests (written with the rosbags writers)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

T0 = 1_741_000_000_000_000_000  # ns


@dataclass
class BagSpec:
    """What to write: frame stamps, pose stamps (NaN poses at given indices), fixes, scans."""

    frame_stamps: list[int] = field(default_factory=lambda: [T0 + i * 100_000_000 for i in range(10)])
    pose_stamps: list[int] = field(default_factory=lambda: [T0 + i * 100_000_000 for i in range(10)])
    nan_pose_indices: tuple[int, ...] = ()
    fix_stamps: list[int] = field(default_factory=lambda: [T0 + i * 200_000_000 for i in range(5)])
    scan_points: list[np.ndarray] = field(default_factory=list)
    width: int = 64
    height: int = 48


def write_bag(path: Path, spec: BagSpec, fmt: str = "mcap") -> Path:
    """Write ``spec`` as ``fmt`` in {"ros1", "mcap", "sqlite3"}; returns the bag path (file or folder)."""
    from rosbags.typesys import Stores, get_typestore

    ros1 = fmt == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]

    def header(t: int, frame: str):
        args = (Time(t // 10**9, t % 10**9), frame)
        return T["std_msgs/msg/Header"](0, *args) if ros1 else T["std_msgs/msg/Header"](*args)

    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=8, storage_plugin=plugin)
        ser = ts.serialize_cdr
    msgs: list[tuple[int, str, object, str]] = []
    img = np.zeros((spec.height, spec.width, 3), np.uint8)
    cv2.circle(img, (spec.width // 2, spec.height // 2), 8, (0, 0, 220), -1)
    jpeg = np.frombuffer(cv2.imencode(".jpg", img)[1].tobytes(), np.uint8)
    CI = T["sensor_msgs/msg/CameraInfo"]
    K = np.array([100.0, 0, spec.width / 2, 0, 100.0, spec.height / 2, 0, 0, 1])
    roi = T["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
    for i, t in enumerate(spec.frame_stamps):
        msgs.append((t, "/cam/image/compressed", T["sensor_msgs/msg/CompressedImage"](header(t, "cam"), "jpeg", jpeg),
                     "sensor_msgs/msg/CompressedImage"))
        if i == 0:
            info = CI(header(t, "cam"), spec.height, spec.width, "plumb_bob", np.zeros(5), K, np.eye(3).ravel(),
                      np.hstack([K.reshape(3, 3), np.zeros((3, 1))]).ravel(), 0, 0, roi)
            msgs.append((t, "/cam/info", info, "sensor_msgs/msg/CameraInfo"))
    P, Q, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"]
    for i, t in enumerate(spec.pose_stamps):
        x = float("nan") if i in spec.nan_pose_indices else 0.1 * i
        msg = T["geometry_msgs/msg/PoseStamped"](header(t, "enu"), Pose(P(x, 0.0, 1.5), Q(0.0, 0.0, 0.0, 1.0)))
        msgs.append((t, "/pose", msg, "geometry_msgs/msg/PoseStamped"))
    for i, t in enumerate(spec.fix_stamps):
        msg = T["sensor_msgs/msg/NavSatFix"](header(t, "gps"), T["sensor_msgs/msg/NavSatStatus"](2, 1),
                                            -28.51 + 1e-6 * i, -50.88, 950.0, np.full(9, 0.0001), 2)
        msgs.append((t, "/fix", msg, "sensor_msgs/msg/NavSatFix"))
    PF = T["sensor_msgs/msg/PointField"]
    for i, pts in enumerate(spec.scan_points):
        t = T0 + i * 100_000_000
        pts = np.asarray(pts, np.float32)
        rec = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
        rec["x"], rec["y"], rec["z"], rec["intensity"] = pts[:, 0], pts[:, 1], pts[:, 2], np.arange(len(pts))
        fields = [PF("x", 0, 7, 1), PF("y", 4, 7, 1), PF("z", 8, 7, 1), PF("intensity", 12, 7, 1)]
        msg = T["sensor_msgs/msg/PointCloud2"](header(t, "lidar"), 1, len(pts), fields, False, 16, 16 * len(pts),
                                              np.frombuffer(rec.tobytes(), np.uint8), True)
        msgs.append((t, "/lidar", msg, "sensor_msgs/msg/PointCloud2"))
    msgs.sort(key=lambda m: m[0])
    with writer:
        conns = {}
        for t, topic, msg, mtype in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, mtype, typestore=ts)
            writer.write(conns[topic], t, ser(msg, mtype))
    return path


TOPICS = {"image": "/cam/image/compressed", "camera_info": "/cam/info", "poses": "/pose", "gnss": "/fix",
          "lidar": "/lidar"}
