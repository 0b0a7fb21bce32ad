"""Configuration of the ingest stage: where the recording is and which topic plays which role."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from stages.config import StageConfig


class TopicMap(StageConfig):
    """Topic name for each role; a role left empty is not read."""

    image: str | None = None
    """sensor_msgs/Image or sensor_msgs/CompressedImage of the left rectified camera"""
    camera_info: str | None = None
    """sensor_msgs/CameraInfo of that camera"""
    gnss: str | None = None
    """sensor_msgs/NavSatFix"""
    poses: str | None = None
    """fused camera-to-world poses: geometry_msgs/PoseStamped, PoseWithCovarianceStamped or nav_msgs/Odometry"""
    raw_vio: str | None = None
    """optional raw VIO / odometry poses (same message types as poses)"""
    imu: str | None = None
    """sensor_msgs/Imu"""
    lidar: str | None = None
    """sensor_msgs/PointCloud2"""
    tf_static: str | None = "/tf_static"
    """tf2_msgs/TFMessage with the rig's static transforms (camera-LiDAR extrinsic); read when the bag has the
    topic, and no error when it has not (many bags do not record it)"""


class BagSource(StageConfig):
    """A ROS 1 ``.bag``, a ROS 2 bag directory (sqlite3 or MCAP) or a bare ``.mcap`` file."""

    kind: Literal["bag"] = "bag"
    paths: tuple[str, ...]
    """bag paths, relative to the run's raw folder (data/raw/<RUN>/) unless absolute; several are read as one"""
    topics: TopicMap = TopicMap()


class FolderColumns(StageConfig):
    """Column names of the folder source's CSV files."""

    stamp_ns: str = "timestamp_ns"
    """pose / GNSS CSV column with the stamp in ns since the epoch"""
    x: str = "tx"
    """pose CSV: camera centre x [m]"""
    y: str = "ty"
    """pose CSV: camera centre y [m]"""
    z: str = "tz"
    """pose CSV: camera centre z [m]"""
    qx: str = "qx"
    """pose CSV: quaternion x"""
    qy: str = "qy"
    """pose CSV: quaternion y"""
    qz: str = "qz"
    """pose CSV: quaternion z"""
    qw: str = "qw"
    """pose CSV: quaternion w"""
    latitude: str = "latitude"
    """GNSS CSV: latitude [deg]"""
    longitude: str = "longitude"
    """GNSS CSV: longitude [deg]"""
    altitude: str = "altitude"
    """GNSS CSV: ellipsoidal height [m]"""
    status: str | None = "status"
    """GNSS CSV: NavSatStatus.status column (absent: every fix counts as a fix)"""


class FolderSource(StageConfig):
    """The paper's data interface: a frames folder, an intrinsics file, a pose CSV and a GNSS CSV."""

    kind: Literal["folder"] = "folder"
    root: str = "."
    """folder holding the files below, relative to the run's raw folder unless absolute"""
    frames_dir: str = "frames"
    """images named by their stamp in ns (e.g. 1741000000123456789.jpg)"""
    intrinsics: str = "intrinsics.txt"
    """text file: 'fx fy cx cy width height' on one line, or key: value lines with those keys"""
    poses_csv: str = "poses.csv"
    """fused camera-to-world poses, one row per pose"""
    gnss_csv: str | None = "gnss.csv"
    """GNSS fixes (optional)"""
    columns: FolderColumns = FolderColumns()


class SyntheticSource(StageConfig):
    """The synthetic twin: the simulate stage writes the bag, ingest reads it like field data."""

    kind: Literal["synthetic"] = "synthetic"
    topics: TopicMap = TopicMap(
        image="/camera/left/image_rect/compressed",
        camera_info="/camera/left/camera_info",
        gnss="/gnss/fix",
        poses="/fusion/camera_pose",
        raw_vio="/vio/camera_pose",
        imu="/imu/data",
        lidar="/lidar/points",
        tf_static="/tf_static",
    )


Source = Annotated[BagSource | FolderSource | SyntheticSource, Field(discriminator="kind")]


class IngestConfig(StageConfig):
    """Ingest: recording -> frames, camera, gnss, poses_fused, raw_vio, imu, lidar tables."""

    source: Source = SyntheticSource()
    """where the recording comes from (bag, folder or synthetic)"""
    pose_tolerance_ns: int = Field(80_000_000, ge=0)
    """largest |frame stamp - pose stamp| for pose-image association [ns] (paper: 80 ms)"""
    min_usable_frame_share: float = Field(0.5, ge=0, le=1)
    """ingest fails when a smaller share of the image messages is usable: kept, with a readable header, a
    supported encoding, a whole JPEG and CameraInfo's size [-] (a recording that loses half its frames has
    a fault to fix before it is mapped; with 0 only a recording without any usable frame fails)"""
    min_usable_pose_share: float = Field(0.5, ge=0, le=1)
    """ingest fails when a smaller share of the pose messages (rows of a pose CSV) is kept: finite, a
    non-zero quaternion, a distinct stamp [-] (no pose kept always fails when poses are configured)"""
    min_frames_with_pose_share: float = Field(0.5, ge=0, le=1)
    """ingest fails when a smaller share of the frames has a pose within pose_tolerance_ns [-] (frames
    without a pose are not mapped)"""
    frames_per_row_group: int = Field(64, ge=1)
    """frames per Parquet row group: the unit a detect partition reads [frames]"""
    scans_per_row_group: int = Field(10, ge=1)
    """LiDAR scans per Parquet row group [scans]"""
    max_gap_report_s: float = Field(1.0, gt=0)
    """gaps between consecutive messages of a topic longer than this are listed in the report [s]"""
