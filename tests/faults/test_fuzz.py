"""Acceptance 2 of issue 17: ROS 1 bag decoding (stages/ingest/bag.py: the reader, message deserialisation and
dispatch) and the folder source's CSV and intrinsics parsing, run on mutated inputs. The only exceptions allowed
are the pipeline's own (PipelineError subclasses: one line and exit 1 in the CLI).

Hypothesis draws a fixed number of examples (the deterministic 'orchard' profile of tests/conftest.py), so the
time is bounded and every CI run tries the same inputs.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas.errors import PipelineError
from stages.ingest.config import BagSource, FolderSource, IngestConfig, TopicMap

T0 = 1_700_000_000_000_000_000
ROLES = {  # role -> (topic, message type); raw_vio is an Odometry topic, the camera a raw or compressed image
    "image": ("/cam/compressed", "sensor_msgs/msg/CompressedImage"),
    "camera_info": ("/cam/info", "sensor_msgs/msg/CameraInfo"),
    "gnss": ("/fix", "sensor_msgs/msg/NavSatFix"),
    "poses": ("/pose", "geometry_msgs/msg/PoseStamped"),
    "raw_vio": ("/odom", "nav_msgs/msg/Odometry"),
    "imu": ("/imu", "sensor_msgs/msg/Imu"),
    "lidar": ("/points", "sensor_msgs/msg/PointCloud2"),
}
RAW_IMAGE = ("/cam/raw", "sensor_msgs/msg/Image")
FUZZ = settings(max_examples=int(os.environ.get("ORCHARD_FUZZ_EXAMPLES", "40")),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
"""examples per fuzz test (the bag-bytes test opens a bag per example, ~0.4 s; the others are ~50 times
faster and draw more); ORCHARD_FUZZ_EXAMPLES=2000 for a longer local run"""


def _messages() -> list[tuple[str, int, bytes]]:
    """Two valid messages of every role (and of the raw image topic, as role ``image_raw``), serialised: 8x8
    frames as CameraInfo says, each with a pose at its stamp (a usable recording, above any usable-share floor)."""
    import cv2

    from sim.bag import Messages

    m = Messages(ros1=True)
    T = m.ts.types
    cam = SimpleNamespace(K=np.array([[8.0, 0, 4], [0, 8, 4], [0, 0, 1]]), fx=8.0, fy=8.0, cx=4.0, cy=4.0, width=8,
                          height=8)
    jpeg = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    out = []
    for i in range(2):
        t = T0 + i * 100_000_000
        pose = m.pose(t, "enu", np.eye(4), np.array([0.0, 0.0, 0.0, 1.0]))
        odom = T["nav_msgs/msg/Odometry"](
            header=m.header(t, "odom"), child_frame_id="base",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose.pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                                   angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                covariance=np.zeros(36)))
        raw = T["sensor_msgs/msg/Image"](header=m.header(t, "cam"), height=8, width=8, encoding="rgb8",
                                         is_bigendian=0, step=24, data=np.zeros(192, np.uint8))
        msgs = {"image": m.image(t, jpeg), "camera_info": m.camera_info(t, cam),
                "gnss": m.navsatfix(t, np.array([-28.5, -51.0, 700.0]), 0, 1, np.eye(3).reshape(-1)),
                "poses": pose, "raw_vio": odom,
                "imu": m.imu(t, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.array([0, 0, 9.8]), np.ones(3),
                             0.1, 0.1),
                "lidar": m.pointcloud(t, np.ones((3, 3), np.float32), np.ones(3, np.float32)),
                "image_raw": raw}
        for role, msg in msgs.items():
            msgtype = RAW_IMAGE[1] if role == "image_raw" else ROLES[role][1]
            out.append((role, t, bytes(m.ts.serialize_ros1(msg, msgtype))))
    return out


MESSAGES = _messages()


def _write_bag(path: Path, messages: list[tuple[str, int, bytes]]) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    path.unlink(missing_ok=True)
    with Writer(path) as w:
        conns = {role: w.add_connection(topic, msgtype, typestore=ts)
                 for role, (topic, msgtype) in {**ROLES, "image_raw": RAW_IMAGE}.items()}
        for role, t, raw in messages:
            w.write(conns[role], t, raw)


def _ingest(path: Path, raw_image: bool = False) -> dict:
    """Read the bag at ``path`` to the end (every output); its ingest report."""
    from stages.ingest.bag import read_bags

    topics = {role: topic for role, (topic, _) in ROLES.items()}
    if raw_image:
        topics["image"] = RAW_IMAGE[0]
    cfg = IngestConfig(source=BagSource(paths=(str(path),), topics=TopicMap(**topics)))
    return dict(read_bags([path], cfg.source.topics, cfg))["ingest_report"]


def _only_pipeline_errors(fn, *args) -> None:
    try:
        fn(*args)
    except PipelineError:
        pass  # a refused input: the CLI prints it as one line (anything else fails the test, with its input)


_WORK = Path(tempfile.mkdtemp(prefix="orchard-fuzz-"))
_BASE_BAG = _WORK / "base.bag"
_write_bag(_BASE_BAG, MESSAGES)
BASE = _BASE_BAG.read_bytes()


def test_the_unmutated_inputs_are_read():
    """The fuzz starts from inputs that ingest reads without error (else every mutation would fail early)."""
    for raw_image in (False, True):
        report = _ingest(_BASE_BAG, raw_image)
        assert report["frames"]["total"] == 2 and report["frames"]["with_pose"] == 2
        assert all(report["topics"][role]["kept"] == 2 for role in ("gnss", "poses", "raw_vio", "imu", "lidar"))
    root = _WORK / "folder-base"
    _write_folder(root, POSES, GNSS, INTRINSICS)
    report = _read_folder(root)
    assert report["frames"]["total"] == 3 and report["frames"]["with_pose"] == 3


flips = st.lists(st.tuples(st.integers(0, len(BASE) - 1), st.integers(0, 255)), min_size=1, max_size=12)


@pytest.mark.fault(item=7, case="fuzz: mutated ROS 1 bag bytes -> only pipeline errors")
@FUZZ
@given(flips=flips, cut=st.one_of(st.none(), st.integers(0, len(BASE))), raw_image=st.booleans())
def test_mutated_bag_bytes(flips, cut, raw_image):
    data = bytearray(BASE)
    for pos, value in flips:
        data[pos] = value
    bag = _WORK / "mutated.bag"
    bag.write_bytes(bytes(data[:cut]))
    _only_pipeline_errors(_ingest, bag, raw_image)


def _mutated(raw: bytes, data) -> bytes:
    """``raw`` with bytes replaced, cut or extended, as drawn."""
    out = bytearray(raw)
    for _ in range(data.draw(st.integers(0, 6))):
        if out:
            out[data.draw(st.integers(0, len(out) - 1))] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        out = out[:data.draw(st.integers(0, len(out)))]
    return bytes(out) + data.draw(st.binary(max_size=16))


@pytest.fixture(scope="module")
def open_reader():
    """An AnyReader open on the unmutated bag: its compiled deserialisers are reused by every example (opening a
    bag compiles them, ~0.4 s)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    reader = AnyReader([_BASE_BAG], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    reader.open()
    yield reader
    reader.close()


def _decode_and_collect(reader, messages: list[tuple[str, int, bytes]]) -> None:
    """What bag.read_bags does with each message after reading it: deserialise, dispatch by role, finish."""
    from stages.ingest.bag import _dispatch, _reader_errors, decode_message
    from stages.ingest.collect import Collector

    errors = _reader_errors()
    col = Collector(IngestConfig())
    for role, (topic, msgtype) in {**ROLES, "image_raw": RAW_IMAGE}.items():
        col.role("image" if role == "image_raw" else role, topic, msgtype)
    for role, t, raw in messages:
        topic, msgtype = RAW_IMAGE if role == "image_raw" else ROLES[role]
        msg = decode_message(reader, raw, msgtype, topic, t, "fuzz.bag", errors)
        for _ in _dispatch(col, "image" if role == "image_raw" else role, topic, msgtype, msg, t, "fuzz.bag"):
            pass
    for _ in col.finish(["fuzz.bag"]):
        pass


@pytest.mark.fault(item=7, case="fuzz: mutated message payloads of every role -> only pipeline errors")
@settings(FUZZ, max_examples=FUZZ.max_examples * 4)
@given(role=st.sampled_from([*ROLES, "image_raw"]), data=st.data())
def test_mutated_message_payloads(open_reader, role, data):
    valid = [m for m in MESSAGES if m[0] == role]
    mutated = (role, valid[0][1], _mutated(valid[0][2], data))
    _only_pipeline_errors(_decode_and_collect, open_reader,
                          [*(m for m in MESSAGES if m[0] != role), mutated, valid[1]])


# --- the folder source ----------------------------------------------------------------------------------------

POSES = "timestamp_ns,tx,ty,tz,qx,qy,qz,qw\n" + "".join(
    f"{T0 + i * 100_000_000},{i * 0.1},0,0,0,0,0,1\n" for i in range(3))
GNSS = "timestamp_ns,latitude,longitude,altitude,status\n" + "".join(
    f"{T0 + i * 100_000_000},-28.5,-51.0,700.0,0\n" for i in range(3))
INTRINSICS = "fx: 256\nfy: 256\ncx: 128\ncy: 80\nwidth: 256\nheight: 160\n"
TOKENS = ["nan", "inf", "-inf", "-1", "0", "1e23", "1" + "0" * 25, "9223372036854775808", "", '"', '""', ",", ";",
          "\x00", "\ufeff", "\u00e9", "\r", "\n", ":", "=", " ", "timestamp_ns", "status", "2", "3", "0.5", "1e-400",
          "0x10", "+", "_", "9" * 400]


def _write_folder(root: Path, poses: str | bytes, gnss: str | bytes, intrinsics: str | bytes) -> None:
    """The folder recording: three 256x160 JPEG frames at the pose stamps, and the three text files."""
    import shutil

    import cv2

    shutil.rmtree(root, ignore_errors=True)
    (root / "frames").mkdir(parents=True)
    jpeg = cv2.imencode(".jpg", np.zeros((160, 256, 3), np.uint8))[1].tobytes()
    for i in range(3):
        (root / "frames" / f"{T0 + i * 100_000_000}.jpg").write_bytes(jpeg)
    for name, text in (("poses.csv", poses), ("gnss.csv", gnss), ("intrinsics.txt", intrinsics)):
        (root / name).write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))


def _read_folder(root: Path) -> dict:
    """Read the folder recording at ``root`` to the end; its ingest report."""
    from stages.ingest.folder import read_folder

    src = FolderSource(root=str(root))
    return dict(read_folder(root, src, IngestConfig(source=src)))["ingest_report"]


def _mutated_text(text: str, data) -> str | bytes:
    """``text`` with tokens inserted or substituted at drawn places, or (sometimes) raw bytes spliced in."""
    for _ in range(data.draw(st.integers(1, 5))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 12)))
        text = text[:i] + data.draw(st.sampled_from(TOKENS)) + text[j:]
    if data.draw(st.integers(0, 9)) == 0:
        raw = text.encode("utf-8")
        i = data.draw(st.integers(0, len(raw)))
        return raw[:i] + data.draw(st.binary(min_size=1, max_size=4)) + raw[i:]
    return text


@pytest.mark.fault(item=7, case="fuzz: mutated folder CSVs and intrinsics -> only pipeline errors")
@settings(FUZZ, max_examples=FUZZ.max_examples * 5)
@given(which=st.sampled_from(["poses", "gnss", "intrinsics"]), data=st.data())
def test_mutated_folder_files(which, data):
    files = {"poses": POSES, "gnss": GNSS, "intrinsics": INTRINSICS}
    files[which] = _mutated_text(files[which], data)
    root = _WORK / "folder"
    _write_folder(root, files["poses"], files["gnss"], files["intrinsics"])
    _only_pipeline_errors(_read_folder, root)
