"""Writing the recording as a real ROS bag with rosbags: ROS 1 ``.bag``, or a ROS 2 bag (MCAP or sqlite3).

Messages are built from the standard definitions of the target distribution's
type store (ROS 1 Noetic, ROS 2 Humble) and serialised in its wire format.
Bag time equals each message's header stamp, and messages are written in
stamp order, so the same inputs give the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.errors import ConfigError
from schemas.types import matrix_to_quat
from sim.camera import CameraModel
from sim.params import BagFormat

MSGTYPES = {
    "image": "sensor_msgs/msg/CompressedImage",
    "camera_info": "sensor_msgs/msg/CameraInfo",
    "gnss": "sensor_msgs/msg/NavSatFix",
    "poses": "geometry_msgs/msg/PoseStamped",
    "raw_vio": "geometry_msgs/msg/PoseStamped",
    "imu": "sensor_msgs/msg/Imu",
    "lidar": "sensor_msgs/msg/PointCloud2",
    "tf_static": "tf2_msgs/msg/TFMessage",
}
"""message type of every role"""

TOPICS = {
    "image": "/camera/left/image_rect/compressed",
    "camera_info": "/camera/left/camera_info",
    "gnss": "/gnss/fix",
    "poses": "/fusion/camera_pose",
    "raw_vio": "/vio/camera_pose",
    "imu": "/imu/data",
    "lidar": "/lidar/points",
    "tf_static": "/tf_static",
}
"""topic of every role (the ingest stage's synthetic-source defaults)"""

FRAME_IDS = {"camera": "camera_left_optical", "enu": "enu", "odom": "vio_odom", "imu": "imu_link",
             "lidar": "lidar_link", "gnss": "gnss_antenna", "vehicle": "base_link"}

PRIORITY = {"tf_static": -1, "camera_info": 0, "image": 1, "poses": 2, "raw_vio": 3, "imu": 4, "gnss": 5, "lidar": 6}
"""order of messages sharing a stamp (CameraInfo before its image)"""


def bag_path(out_dir: Path, fmt: BagFormat, name: str) -> Path:
    """``<out>/<name>.bag`` for ROS 1, ``<out>/<name>_<fmt>/`` (a bag folder) for ROS 2."""
    if fmt == "ros1":
        return Path(out_dir) / f"{name}.bag"
    if fmt in ("mcap", "sqlite3"):
        return Path(out_dir) / f"{name}_{fmt}"
    raise ConfigError(f"unknown bag format {fmt!r}: use ros1, mcap or sqlite3")


class Messages:
    """Builds and serialises the recording's messages for one type store."""

    def __init__(self, ros1: bool):
        from rosbags.typesys import Stores, get_typestore

        self.ros1 = ros1
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:  # Noetic's store lacks tf2_msgs; its definition is one line
            from rosbags.typesys import get_types_from_msg

            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                "tf2_msgs/msg/TFMessage"))
        T = self.ts.types
        self._Time = T["builtin_interfaces/msg/Time"]
        self._Header = T["std_msgs/msg/Header"]
        self._types = T

    def serialize(self, msg, role: str) -> bytes:
        mt = MSGTYPES[role]
        data = self.ts.serialize_ros1(msg, mt) if self.ros1 else self.ts.serialize_cdr(msg, mt)
        return bytes(data)

    def header(self, stamp_ns: int, frame_id: str):
        stamp = self._Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
        if self.ros1:
            return self._Header(seq=0, stamp=stamp, frame_id=frame_id)
        return self._Header(stamp=stamp, frame_id=frame_id)

    def image(self, stamp_ns: int, jpeg: bytes):
        return self._types["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp_ns, FRAME_IDS["camera"]), format="jpeg", data=np.frombuffer(jpeg, np.uint8))

    def camera_info(self, stamp_ns: int, cam: CameraModel):
        T = self._types
        K = cam.K.reshape(-1)
        P = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], float)
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        kw = dict(header=self.header(stamp_ns, FRAME_IDS["camera"]), height=cam.height, width=cam.width,
                  distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi)
        arrays = {"d": np.zeros(5), "k": K, "r": np.eye(3).reshape(-1), "p": P}
        kw.update({(k.upper() if self.ros1 else k): v for k, v in arrays.items()})
        return T["sensor_msgs/msg/CameraInfo"](**kw)

    def pose(self, stamp_ns: int, frame_id: str, T44: np.ndarray, quat: np.ndarray):
        T = self._types
        p = T44[:3, 3]
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(quat[0]), y=float(quat[1]), z=float(quat[2]),
                                                          w=float(quat[3])))
        return T["geometry_msgs/msg/PoseStamped"](header=self.header(stamp_ns, frame_id), pose=pose)

    def navsatfix(self, stamp_ns: int, lla: np.ndarray, status: int, service: int, cov: np.ndarray):
        T = self._types
        st = T["sensor_msgs/msg/NavSatStatus"](status=int(status), service=int(service))
        return T["sensor_msgs/msg/NavSatFix"](
            header=self.header(stamp_ns, FRAME_IDS["gnss"]), status=st, latitude=float(lla[0]),
            longitude=float(lla[1]), altitude=float(lla[2]), position_covariance=np.asarray(cov, float),
            position_covariance_type=2)

    def imu(self, stamp_ns: int, q: np.ndarray, w: np.ndarray, a: np.ndarray, q_var: np.ndarray, w_var: float,
            a_var: float):
        T = self._types
        V3 = T["geometry_msgs/msg/Vector3"]
        return T["sensor_msgs/msg/Imu"](
            header=self.header(stamp_ns, FRAME_IDS["imu"]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
            orientation_covariance=np.diag(q_var).reshape(-1).astype(float),
            angular_velocity=V3(x=float(w[0]), y=float(w[1]), z=float(w[2])),
            angular_velocity_covariance=(np.eye(3) * w_var).reshape(-1),
            linear_acceleration=V3(x=float(a[0]), y=float(a[1]), z=float(a[2])),
            linear_acceleration_covariance=(np.eye(3) * a_var).reshape(-1))

    def tf_static(self, stamp_ns: int, transforms: dict[str, np.ndarray]):
        """The rig's static transforms as a robot publishes them on ``/tf_static``: ``transforms`` maps each
        child frame to ``T_parent_child (4, 4)`` with parent the vehicle frame (``base_link``)."""
        T = self._types
        out = []
        for child, M in transforms.items():
            q = matrix_to_quat(np.asarray(M, float)[None, :3, :3])[0]
            p = np.asarray(M, float)[:3, 3]
            tf = T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                           w=float(q[3])))
            out.append(T["geometry_msgs/msg/TransformStamped"](
                header=self.header(stamp_ns, FRAME_IDS["vehicle"]), child_frame_id=child, transform=tf))
        return T["tf2_msgs/msg/TFMessage"](transforms=out)

    def pointcloud(self, stamp_ns: int, xyz: np.ndarray, intensity: np.ndarray):
        T = self._types
        PF = T["sensor_msgs/msg/PointField"]
        fields = [PF(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(("x", "y", "z", "intensity"))]
        data = np.empty((len(xyz), 4), "<f4")
        data[:, :3] = xyz
        data[:, 3] = intensity
        return T["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp_ns, FRAME_IDS["lidar"]), height=1, width=len(xyz), fields=fields,
            is_bigendian=False, point_step=16, row_step=16 * len(xyz), data=data.reshape(-1).view(np.uint8),
            is_dense=True)


class BagWriter:
    """One bag being written: ``write(role, stamp_ns, serialized)`` in stamp order, closed on exit."""

    def __init__(self, path: Path, fmt: BagFormat):
        self.path = Path(path)
        self.fmt = fmt
        self.messages = Messages(ros1=fmt == "ros1")
        self._conns: dict[str, object] = {}
        self._writer = None

    def __enter__(self) -> BagWriter:
        if self.fmt == "ros1":
            from rosbags.rosbag1 import Writer

            self._writer = Writer(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if self.fmt == "mcap" else StoragePlugin.SQLITE3
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        self._writer.open()
        for role, topic in TOPICS.items():
            self._conns[role] = self._writer.add_connection(topic, MSGTYPES[role], typestore=self.messages.ts)
        return self

    def write(self, role: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._conns[role], int(stamp_ns), data)

    def __exit__(self, *exc) -> None:
        self._writer.close()
