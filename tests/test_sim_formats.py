"""ROS 1 and ROS 2 (MCAP, sqlite3) outputs, read back by readers independent of the ingest stage's AnyReader."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from schemas.ground_truth import read_scene, read_truth
from sim import generate, preset, with_overrides
from sim.bag import MSGTYPES, TOPICS

pytestmark = pytest.mark.slow  # full bags generated in three formats and read back

SHORT = with_overrides(preset("tiny"), max_duration_s=2.5)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    base = tmp_path_factory.mktemp("sim-fmt")
    return {fmt: generate(SHORT, base / fmt, seed=3, bag_format=fmt, workers=1) for fmt in ("ros1", "mcap", "sqlite3")}


def _expected_counts(res) -> dict[str, int]:
    scene = read_scene(res.truth)
    n = scene["camera"]["frames"]
    return {TOPICS["image"]: n, TOPICS["camera_info"]: n, TOPICS["poses"]: n, TOPICS["raw_vio"]: n,
            TOPICS["gnss"]: read_truth(res.truth, "gnss").num_rows,
            TOPICS["lidar"]: read_truth(res.truth, "lidar_scans").num_rows,
            TOPICS["imu"]: int(round((scene["end_stamp_ns"] - scene["start_stamp_ns"]) / 1e9
                                     * SHORT.imu.rate_hz)) + 1,
            TOPICS["tf_static"]: 1}


def _check_stream(msgs: list, res) -> None:
    """``msgs``: (topic, msgtype, bag time, deserialised message) in file order."""
    counts = collections.Counter(m[0] for m in msgs)
    assert dict(counts) == _expected_counts(res)
    times = [m[2] for m in msgs]
    assert times == sorted(times)
    by_role = {v: k for k, v in TOPICS.items()}
    for topic, msgtype, t, msg in msgs:
        assert msgtype == MSGTYPES[by_role[topic]]
        if topic == TOPICS["tf_static"]:
            continue  # a TFMessage has no header of its own, each of its transforms has one
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == t
    fixes = [m[3] for m in msgs if m[0] == TOPICS["gnss"]]
    g = read_truth(res.truth, "gnss")
    assert [int(f.status.status) for f in fixes] == g.column("status").to_pylist()
    assert all(f.position_covariance_type == 2 and f.position_covariance[0] > 0 for f in fixes)
    img = [m[3] for m in msgs if m[0] == TOPICS["image"]]
    assert all(m.format == "jpeg" and m.header.frame_id == "camera_left_optical" for m in img)
    assert bytes(np.asarray(img[0].data[:2], np.uint8)) == b"\xff\xd8"
    poses = [m[3] for m in msgs if m[0] == TOPICS["poses"]]
    assert {p.header.frame_id for p in poses} == {"enu"}
    q = np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
                  for p in poses])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    (tf,) = [m[3] for m in msgs if m[0] == TOPICS["tf_static"]]
    scene = read_scene(res.truth)
    by_child = {t.child_frame_id: t for t in tf.transforms}
    for child, key in (("camera_left_optical", "T_vehicle_camera"), ("lidar_link", "T_vehicle_lidar")):
        t = by_child[child].transform.translation
        assert by_child[child].header.frame_id == "base_link"
        assert np.allclose([t.x, t.y, t.z], np.asarray(scene["extrinsics"][key])[:3, 3], atol=1e-12)
    clouds = [m[3] for m in msgs if m[0] == TOPICS["lidar"]]
    assert [f.name for f in clouds[0].fields] == ["x", "y", "z", "intensity"]
    assert all(f.datatype == 7 for f in clouds[0].fields) and clouds[0].point_step == 16
    assert [c.width for c in clouds] == read_truth(res.truth, "lidar_scans").column("n_points").to_pylist()


def test_ros1_bag_with_rosbags_rosbag1_reader(bags):
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    res = bags["ros1"]
    assert res.bag.suffix == ".bag" and res.bag.is_file()
    ts = get_typestore(Stores.ROS1_NOETIC)
    # rosbags' Noetic store has geometry_msgs but not tf2_msgs: declare /tf_static's type as ROS defines it
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    with Reader(res.bag) as r:
        msgs = [(c.topic, c.msgtype, t, ts.deserialize_ros1(raw, c.msgtype)) for c, t, raw in r.messages()]
    _check_stream(msgs, res)


def test_mcap_bag_with_the_mcap_package(bags):
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    res = bags["mcap"]
    files = list(res.bag.glob("*.mcap"))
    assert res.bag.is_dir() and len(files) == 1 and files[0].stem == res.bag.name
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with open(files[0], "rb") as fh:
        reader = make_reader(fh)
        msgs = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "cdr" and message.publish_time == message.log_time
            msgs.append((channel.topic, schema.name, message.log_time,
                         ts.deserialize_cdr(message.data, schema.name)))
    _check_stream(msgs, res)


def test_sqlite3_bag_with_rosbags_rosbag2_reader(bags):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    res = bags["sqlite3"]
    assert len(list(res.bag.glob("*.db3"))) == 1
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(res.bag) as r:
        msgs = [(c.topic, c.msgtype, t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in r.messages()]
    _check_stream(msgs, res)


def test_every_format_ingests_identically(bags):
    from stages.ingest import IngestConfig, ingest

    summaries = {}
    for fmt, res in bags.items():
        out = collections.defaultdict(int)
        stamps = []
        for name, chunk in ingest(sources=[res.bag], config=IngestConfig()):
            if name == "ingest_report":
                continue
            out[name] += chunk.num_rows
            if name == "frames":
                stamps += chunk.column("stamp_ns").to_pylist()
        summaries[fmt] = (dict(out), stamps)
    assert summaries["ros1"] == summaries["mcap"] == summaries["sqlite3"]
