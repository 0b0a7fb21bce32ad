"""The tiny twin's recording rewritten as a field recording, intact or broken in a known way.

The ``tiny`` run's simulate stage writes a ROS 1 bag; :func:`rewrite_bag` copies its camera, CameraInfo,
GNSS and fused-pose topics into a new bag, passing every image through a function that may break it, and
:func:`export_folder` writes the same recording as the folder source (frames named by stamp, intrinsics,
poses.csv, gnss.csv). :func:`bag_run` and :func:`folder_run` are the run configs that read them with the
tiny run's other settings.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

TOPICS = {"image": "/camera/left/image_rect/compressed", "camera_info": "/camera/left/camera_info",
          "gnss": "/gnss/fix", "poses": "/fusion/camera_pose"}
"""the twin's topics that a camera run needs (IMU, LiDAR and raw VIO are left out: ingest only counts them)"""

LEVER_ARM = "[0.05, -0.55, -0.30]"
"""the tiny run's georef.lever_arm_m (data/runs/tiny.yaml)"""

RawImage = tuple[str, int, int, int, bytes]
"""a raw sensor_msgs/Image: encoding, width [px], height [px], step [bytes], data"""


def bag_run(bag: str = "tiny.bag", extra: str = "", image_topic: str = TOPICS["image"]) -> str:
    """The run config reading ``bag`` (in data/raw/<RUN>/) with the tiny run's georef settings, plus ``extra``."""
    topics = {**TOPICS, "image": image_topic}
    listed = ", ".join(f"{k}: {v}" for k, v in topics.items())
    return (f"ingest:\n  source:\n    kind: bag\n    paths: [{bag}]\n    topics: {{{listed}}}\n"
            f"georef:\n  lever_arm_m: {LEVER_ARM}\n{extra}")


def folder_run(root: str = "rec", extra: str = "") -> str:
    """The run config reading the folder ``root`` (in data/raw/<RUN>/) with the tiny run's georef settings."""
    return (f"ingest:\n  source:\n    kind: folder\n    root: {root}\ngeoref:\n  lever_arm_m: {LEVER_ARM}\n"
            f"{extra}")


def rewrite_bag(src: Path, dst: Path, image: Callable[[int, bytes], bytes | RawImage] | None = None,
                camera_size: tuple[int, int] | None = None, image_topic: str = TOPICS["image"]) -> Path:
    """Copy the twin's camera run topics of ``src`` into the ROS 1 bag ``dst``.

    ``image(i, jpeg)`` gives the ``i``-th frame's new payload: bytes (a CompressedImage with that data) or a
    :data:`RawImage` (a sensor_msgs/Image, written on ``image_topic``); ``camera_size`` (width, height) [px]
    replaces the CameraInfo's size.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    dst.parent.mkdir(parents=True, exist_ok=True)
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    with AnyReader([src]) as reader, Writer(dst) as writer:
        conns = [c for c in reader.connections if c.topic in TOPICS.values()]
        out: dict[str, object] = {}
        i = 0
        for conn, bag_t, raw in reader.messages(connections=conns):
            topic, msgtype = conn.topic, conn.msgtype
            if topic == TOPICS["image"] and image is not None:
                msg = ts.deserialize_ros1(raw, msgtype)
                payload = image(i, bytes(msg.data))
                i += 1
                if isinstance(payload, tuple):
                    enc, w, h, step, data = payload
                    topic, msgtype = image_topic, "sensor_msgs/msg/Image"
                    msg = T[msgtype](msg.header, h, w, enc, 0, step, np.frombuffer(data, np.uint8))
                else:
                    msg = dataclasses.replace(msg, data=np.frombuffer(payload, np.uint8))
                raw = ts.serialize_ros1(msg, msgtype)
            elif topic == TOPICS["camera_info"] and camera_size is not None:
                msg = ts.deserialize_ros1(raw, msgtype)
                raw = ts.serialize_ros1(dataclasses.replace(msg, width=camera_size[0], height=camera_size[1]),
                                        msgtype)
            if topic not in out:
                out[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(out[topic], bag_t, raw)
    return dst


def export_folder(src: Path, root: Path) -> Path:
    """Write the twin's recording ``src`` as the folder source under ``root``; returns ``root``."""
    from rosbags.highlevel import AnyReader

    (root / "frames").mkdir(parents=True)
    poses, fixes = [], []
    with AnyReader([src]) as reader:
        conns = [c for c in reader.connections if c.topic in TOPICS.values()]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)
            if conn.topic == TOPICS["image"]:
                (root / "frames" / f"{stamp}.jpg").write_bytes(bytes(msg.data))
            elif conn.topic == TOPICS["camera_info"] and not (root / "intrinsics.txt").exists():
                k = np.asarray(msg.K if hasattr(msg, "K") else msg.k, float)
                fx, fy, cx, cy = (float(k[j]) for j in (0, 4, 2, 5))
                (root / "intrinsics.txt").write_text(f"fx: {fx!r}\nfy: {fy!r}\ncx: {cx!r}\ncy: {cy!r}\n"
                                                     f"width: {msg.width}\nheight: {msg.height}\n")
            elif conn.topic == TOPICS["poses"]:
                p, q = msg.pose.position, msg.pose.orientation
                poses.append([stamp, p.x, p.y, p.z, q.x, q.y, q.z, q.w])
            elif conn.topic == TOPICS["gnss"]:
                fixes.append([stamp, msg.latitude, msg.longitude, msg.altitude, msg.status.status])
    write_csv(root / "poses.csv", ["timestamp_ns", "tx", "ty", "tz", "qx", "qy", "qz", "qw"], poses)
    write_csv(root / "gnss.csv", ["timestamp_ns", "latitude", "longitude", "altitude", "status"], fixes)
    return root


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a CSV file, as text."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def write_csv(path: Path, header: list[str], rows: list) -> None:
    """Write ``rows`` under ``header``; floats as ``repr`` (round trip exact)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([[repr(v) if isinstance(v, float) else v for v in r] for r in rows])
