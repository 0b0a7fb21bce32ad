"""Reading ROS 1 / ROS 2 (sqlite3, MCAP) bags with rosbags, streaming messages into a Collector."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from schemas.errors import BagReadError, InputDataError, InputNotFoundError, TopicError
from stages.ingest.collect import Collector
from stages.ingest.config import IngestConfig, TopicMap
from stages.ingest.frame_checks import encoded_frame, raw_frame_problem
from stages.ingest.paths import check_bag_path
from stages.ingest.pointcloud import decode_xyzi
from stages.ingest.values import check_camera, check_fix
from stages.common.progress import tracked

log = logging.getLogger(__name__)

ACCEPTED_TYPES = {
    "image": {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"},
    "camera_info": {"sensor_msgs/msg/CameraInfo"},
    "gnss": {"sensor_msgs/msg/NavSatFix"},
    "poses": {"geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry"},
    "raw_vio": {"geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
                "nav_msgs/msg/Odometry"},
    "imu": {"sensor_msgs/msg/Imu"},
    "lidar": {"sensor_msgs/msg/PointCloud2"},
    "tf_static": {"tf2_msgs/msg/TFMessage"},
}

OPTIONAL_ROLES = {"tf_static"}
"""roles whose topic may be absent from the bag without an error"""
PROGRESS_EVERY = 256
"""messages between two progress reports (a bar on the terminal while a long bag is read)"""


def _reader_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as R1Error
    from rosbags.rosbag2 import ReaderError as R2Error

    errs: list[type[BaseException]] = [AnyReaderError, R1Error, R2Error, EOFError, OSError, ValueError, KeyError,
                                       IndexError, AssertionError]
    try:
        import struct
        import zlib

        errs += [struct.error, zlib.error]
    except ImportError:  # pragma: no cover - stdlib
        pass
    try:
        from rosbags.serde import SerdeError

        errs.append(SerdeError)
    except ImportError:  # pragma: no cover - older rosbags
        pass
    return tuple(errs)


def _stamp(header, bag_time_ns: int) -> int:
    s = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return s if s > 0 else int(bag_time_ns)


def read_bags(paths: Sequence[Path], topics: TopicMap, config: IngestConfig) -> Iterator[tuple[str, object]]:
    """Stream every configured topic of the bag(s) into ingest outputs ``(name, chunk)``."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    for p in paths:
        if not Path(p).exists():
            raise InputNotFoundError(f"bag not found: {p}")
        check_bag_path(Path(p))
    where = ", ".join(str(p) for p in paths)
    errors = _reader_errors()
    reader = AnyReader([Path(p) for p in paths], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except errors as exc:
        raise BagReadError(f"{where}: cannot open bag: {exc}") from exc
    try:
        yield from _read_open(reader, where, topics, config, errors)
    finally:
        reader.close()


def _read_open(reader, where: str, topics: TopicMap, config: IngestConfig, errors) -> Iterator[tuple[str, object]]:
    by_topic: dict[str, list] = {}
    for c in reader.connections:
        by_topic.setdefault(c.topic, []).append(c)
    roles: dict[str, str] = {r: t for r, t in topics.model_dump().items() if t}
    if not roles:
        raise TopicError(f"{where}: ingest.source.topics names no topic; the bag has: {sorted(by_topic)}")
    col = Collector(config)
    conn_role: dict[int, str] = {}
    for role, topic in roles.items():
        conns = by_topic.get(topic)
        if not conns and role in OPTIONAL_ROLES:
            log.info("ingest: %s has no %s topic %r; continuing without it", where, role, topic)
            continue
        if not conns:
            listing = ", ".join(f"{t} ({by_topic[t][0].msgtype})" for t in sorted(by_topic))
            raise TopicError(f"{where}: topic {topic!r} (ingest.source.topics.{role}) is not in the bag; "
                             f"the bag has: {listing}")
        msgtype = conns[0].msgtype
        if msgtype not in ACCEPTED_TYPES[role]:
            raise TopicError(f"{where}: topic {topic!r} (ingest.source.topics.{role}) has type {msgtype}, "
                             f"expected one of {sorted(ACCEPTED_TYPES[role])}")
        col.role(role, topic, msgtype)
        for c in conns:
            conn_role[c.id] = role
    wanted = [c for c in reader.connections if c.id in conn_role]
    total = sum(int(getattr(c, "msgcount", 0) or 0) for c in wanted) or None  # the bag's index counts them
    it = reader.messages(connections=wanted)
    with tracked("messages", unit="msg") as report:
        done = 0
        while True:
            try:
                item = next(it)
            except StopIteration:
                break
            except errors as exc:
                raise BagReadError(f"{where}: bag is truncated or corrupt while reading messages: {exc}") from exc
            conn, bag_t, raw = item
            msg = decode_message(reader, raw, conn.msgtype, conn.topic, bag_t, where, errors)
            yield from _dispatch(col, conn_role[conn.id], conn.topic, conn.msgtype, msg, bag_t, where)
            done += 1
            if done % PROGRESS_EVERY == 0:
                report(done, total)
        report(done, total)
    yield from col.finish([str(p) for p in reader.paths])


def decode_message(reader, raw: bytes, msgtype: str, topic: str, bag_t: int, where: str, errors):
    """The message ``raw`` of type ``msgtype`` deserialised by ``reader`` (an open AnyReader); ``errors`` (see
    :func:`_reader_errors`) become :class:`BagReadError` naming the bag, topic and bag time."""
    try:
        return reader.deserialize(raw, msgtype)
    except errors as exc:
        raise BagReadError(f"{where}: cannot deserialize a {msgtype} message on {topic} at bag time {bag_t} ns: "
                           f"{exc}") from exc


def _dispatch(col: Collector, role: str, topic: str, msgtype: str, msg, bag_t: int, where: str):
    if role == "image":
        stamp = _stamp(msg.header, bag_t)
        col.sensor_frame("image", msg.header.frame_id)
        data = bytes(np.asarray(msg.data, dtype=np.uint8))
        if msgtype.endswith("CompressedImage"):
            fmt, w, h, problem = encoded_frame(data, msg.format)
            yield from col.add_frame(stamp, fmt, w, h, data, problem=problem)
        else:
            if len(data) < int(msg.step) * int(msg.height):
                col.drop_frame("short_image_data")
                return
            yield from col.add_frame(stamp, f"raw:{msg.encoding}:{int(msg.step)}", int(msg.width), int(msg.height),
                                     data, problem=raw_frame_problem(msg.encoding))
    elif role == "lidar":
        xyz, inten = decode_xyzi(msg, f"{where} topic {topic}")
        col.sensor_frame("lidar", msg.header.frame_id)
        yield from col.add_scan(_stamp(msg.header, bag_t), xyz, inten)
    elif role == "tf_static":
        for t in msg.transforms:
            p, q = t.transform.translation, t.transform.rotation
            col.add_transform(_stamp(t.header, bag_t), t.header.frame_id, t.child_frame_id,
                              (float(p.x), float(p.y), float(p.z), float(q.x), float(q.y), float(q.z), float(q.w)))
    elif role == "camera_info":
        K = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64).reshape(-1)
        if K.size != 9 or not np.isfinite(K).all() or K[0] <= 0 or K[4] <= 0:
            raise InputDataError(f"{where}: topic {topic}: CameraInfo field K = {K.tolist()} is not a valid "
                                 f"intrinsic matrix")
        D = np.asarray(msg.d if hasattr(msg, "d") else msg.D, dtype=np.float64).reshape(-1)
        col.set_camera(check_camera({
            "camera_frame": msg.header.frame_id, "width_px": int(msg.width), "height_px": int(msg.height),
            "fx_px": float(K[0]), "fy_px": float(K[4]), "cx_px": float(K[2]), "cy_px": float(K[5]),
            "distortion_model": msg.distortion_model or "none", "distortion": D.tolist()},
            f"{where}: topic {topic}: CameraInfo"))
    elif role == "gnss":
        cov = np.asarray(msg.position_covariance, dtype=np.float64).reshape(-1)
        stamp = _stamp(msg.header, bag_t)
        lat, lon, alt = float(msg.latitude), float(msg.longitude), float(msg.altitude)
        check_fix(lat, lon, alt, f"{where}: topic {topic}: NavSatFix at stamp {stamp} ns")
        col.add_row("gnss", role, stamp, (lat, lon, alt, int(msg.status.status), int(msg.status.service),
                                          cov.tolist(), int(msg.position_covariance_type)))
    elif role in ("poses", "raw_vio"):
        pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
        p, q = pose.position, pose.orientation
        col.add_row("poses_fused" if role == "poses" else "raw_vio", role, _stamp(msg.header, bag_t),
                    (float(p.x), float(p.y), float(p.z), float(q.x), float(q.y), float(q.z), float(q.w)))
    elif role == "imu":
        q, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        col.add_row("imu", role, _stamp(msg.header, bag_t),
                    (float(q.x), float(q.y), float(q.z), float(q.w), float(w.x), float(w.y), float(w.z),
                     float(a.x), float(a.y), float(a.z)))
