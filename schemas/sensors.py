"""Schemas of the ingest stage's artifacts: what a recording holds, in its own frames."""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

STAMP = Column("stamp_ns", pa.int64(), "header stamp, nanoseconds since the Unix epoch (UTC)", unit="ns")
_QUAT = tuple(
    Column(n, pa.float64(), f"orientation quaternion component {n[1]} (x, y, z, w order, Hamilton)")
    for n in ("qx", "qy", "qz", "qw")
)

FRAMES = TableSchema(
    "frames",
    "Camera frames in time order, one row per image (left rectified camera).",
    (
        Column("frame_id", pa.int64(), "frame index in stamp order, starting at 0"),
        STAMP,
        Column("encoding", pa.string(), "jpeg, png, or a raw sensor_msgs/Image encoding such as rgb8/bgr8/mono8"),
        Column("width_px", pa.int32(), "image width", unit="px"),
        Column("height_px", pa.int32(), "image height", unit="px"),
        Column("image", pa.binary(), "encoded image bytes (null when the frame is a file path)", nullable=True),
        Column("path", pa.string(), "image file path for folder sources (null for bag sources)", nullable=True),
    ),
)

FRAME_INDEX = TableSchema(
    "frame_index",
    "Pose association of every frame: nearest fused pose by stamp within the tolerance.",
    (
        Column("frame_id", pa.int64(), "frame index (frames.frame_id)"),
        STAMP,
        Column("pose_index", pa.int64(), "row of poses_fused nearest in stamp (null when none within tolerance)",
               nullable=True),
        Column("pose_dt_ns", pa.int64(), "pose stamp minus frame stamp", unit="ns", nullable=True),
        Column("has_pose", pa.bool_(), "a pose lies within the association tolerance"),
    ),
)

CAMERA = TableSchema(
    "camera",
    "Intrinsics of the camera (one row): from sensor_msgs/CameraInfo or an intrinsics file.",
    (
        Column("camera_frame", pa.string(), "frame_id of the camera messages"),
        Column("width_px", pa.int32(), "image width", unit="px"),
        Column("height_px", pa.int32(), "image height", unit="px"),
        Column("fx_px", pa.float64(), "focal length along x", unit="px"),
        Column("fy_px", pa.float64(), "focal length along y", unit="px"),
        Column("cx_px", pa.float64(), "principal point x", unit="px", frame="image"),
        Column("cy_px", pa.float64(), "principal point y", unit="px", frame="image"),
        Column("distortion_model", pa.string(), "distortion model name (plumb_bob, equidistant, none)"),
        Column("distortion", pa.list_(pa.float64()), "distortion coefficients in the model's order"),
    ),
)

GNSS = TableSchema(
    "gnss",
    "GNSS fixes as recorded (sensor_msgs/NavSatFix), WGS84.",
    (
        STAMP,
        Column("latitude_deg", pa.float64(), "geodetic latitude", unit="deg", frame="wgs84"),
        Column("longitude_deg", pa.float64(), "geodetic longitude", unit="deg", frame="wgs84"),
        Column("altitude_m", pa.float64(), "height above the WGS84 ellipsoid", unit="m", frame="wgs84"),
        Column("status", pa.int8(), "NavSatStatus.status: -1 no fix, 0 fix, 1 SBAS, 2 GBAS/RTK"),
        Column("service", pa.uint16(), "NavSatStatus.service bit mask"),
        Column("covariance_m2", pa.list_(pa.float64(), 9), "position covariance, row-major 3x3, ENU", unit="m^2",
               frame="enu"),
        Column("covariance_type", pa.int8(), "0 unknown, 1 approximated, 2 diagonal known, 3 known"),
    ),
)

POSES = TableSchema(
    "poses",
    "Camera-to-world poses as recorded (fused GNSS-VIO or raw VIO/odometry), in the recording's world frame.",
    (
        STAMP,
        Column("x_m", pa.float64(), "position x", unit="m", frame="world"),
        Column("y_m", pa.float64(), "position y", unit="m", frame="world"),
        Column("z_m", pa.float64(), "position z", unit="m", frame="world"),
        *_QUAT,
    ),
)

IMU = TableSchema(
    "imu",
    "IMU samples (sensor_msgs/Imu) in the IMU frame.",
    (
        STAMP,
        *_QUAT,
        Column("wx_rad_s", pa.float64(), "angular velocity x", unit="rad/s", frame="imu"),
        Column("wy_rad_s", pa.float64(), "angular velocity y", unit="rad/s", frame="imu"),
        Column("wz_rad_s", pa.float64(), "angular velocity z", unit="rad/s", frame="imu"),
        Column("ax_m_s2", pa.float64(), "linear acceleration x", unit="m/s^2", frame="imu"),
        Column("ay_m_s2", pa.float64(), "linear acceleration y", unit="m/s^2", frame="imu"),
        Column("az_m_s2", pa.float64(), "linear acceleration z", unit="m/s^2", frame="imu"),
    ),
)

LIDAR = TableSchema(
    "lidar",
    "LiDAR points (sensor_msgs/PointCloud2), one row per point, scans contiguous; one Parquet row group holds"
    " whole scans so a partition reads scans without the rest.",
    (
        Column("scan_id", pa.int32(), "scan index in stamp order, starting at 0"),
        STAMP,
        Column("x_m", pa.float32(), "point x", unit="m", frame="lidar"),
        Column("y_m", pa.float32(), "point y", unit="m", frame="lidar"),
        Column("z_m", pa.float32(), "point z", unit="m", frame="lidar"),
        Column("intensity", pa.float32(), "return intensity (NaN when the cloud has no intensity field)"),
    ),
)

TRANSFORMS = TableSchema(
    "transforms",
    "Static transforms of the rig as recorded on /tf_static (tf2_msgs/TFMessage), one row per parent-child pair:"
    " T_parent_child maps points in the child frame into the parent frame (the last message of a pair wins).",
    (
        STAMP,
        Column("parent_frame", pa.string(), "header.frame_id of the TransformStamped"),
        Column("child_frame", pa.string(), "child_frame_id of the TransformStamped"),
        Column("x_m", pa.float64(), "translation x of the child origin in the parent frame", unit="m", frame="parent"),
        Column("y_m", pa.float64(), "translation y of the child origin in the parent frame", unit="m", frame="parent"),
        Column("z_m", pa.float64(), "translation z of the child origin in the parent frame", unit="m", frame="parent"),
        *_QUAT,
    ),
)

SENSOR_FRAMES = TableSchema(
    "sensor_frames",
    "The TF frame of each sensor role, from the header.frame_id of its first message (camera, lidar).",
    (
        Column("role", pa.string(), "ingest role: image, lidar"),
        Column("frame_id", pa.string(), "header.frame_id of the role's first message"),
    ),
)
