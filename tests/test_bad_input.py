"""Bad input gets one clear line and exit code 1, and nothing already written is damaged."""

from __future__ import annotations

import shutil

import pytest

from tests.conftest import HUSKY_RUN


def one_line_error(rc: int, err: str) -> str:
    assert rc == 1
    lines = [ln for ln in err.strip().splitlines() if not ln[:2].isdigit()]  # drop log lines (HH:MM:SS ...)
    assert len(lines) == 1, err
    assert lines[0].startswith("orchard: error: ")
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def good_run(husky_project):
    """A completed run whose artifacts every bad-input case must leave byte-identical."""
    assert husky_project.cli("run", "husky")[0] == 0
    return husky_project, husky_project.snapshot("husky")


def test_missing_bag_path(good_run):
    p, snap = good_run
    p.write_run("husky", HUSKY_RUN.format(bag="nowhere/test1.bag"))
    line = one_line_error(*p.cli("run", "husky")[::2])
    assert "data/raw/husky/nowhere/test1.bag" in line and "bag not found" in line
    assert p.snapshot("husky") == snap


def test_truncated_bag(good_run):
    p, snap = good_run
    src = p.root / "data" / "raw" / "husky" / "test1.bag"
    cut = src.with_name("cut.bag")
    cut.write_bytes(src.read_bytes()[:700_000])
    p.write_run("husky", HUSKY_RUN.format(bag="cut.bag"))
    line = one_line_error(*p.cli("run", "husky")[::2])
    assert "cut.bag" in line and ("damaged" in line or "truncated" in line or "corrupt" in line)
    assert p.snapshot("husky") == snap


def test_truncated_bag_cut_inside_a_chunk(good_run):
    """A bag cut mid-way through its data but with its end (index) intact still fails cleanly."""
    p, snap = good_run
    src = p.root / "data" / "raw" / "husky" / "test1.bag"
    data = bytearray(src.read_bytes())
    # zero a stretch of chunk data in the middle: the index is fine, the records are not
    mid = len(data) // 2
    data[mid:mid + 200_000] = bytes(200_000)
    bad = src.with_name("holed.bag")
    bad.write_bytes(bytes(data))
    p.write_run("husky", HUSKY_RUN.format(bag="holed.bag"))
    rc, _, err = p.cli("run", "husky")
    line = one_line_error(rc, err)
    assert "holed.bag" in line
    assert p.snapshot("husky") == snap


def test_topic_absent_from_bag(good_run):
    p, snap = good_run
    p.write_run("husky", HUSKY_RUN.format(bag="test1.bag").replace("imu: /imu/data", "imu: /imu/missing"))
    line = one_line_error(*p.cli("run", "husky")[::2])
    assert "'/imu/missing'" in line and "ingest.source.topics.imu" in line and "/imu/data" in line
    assert p.snapshot("husky") == snap


def test_topic_of_wrong_type(good_run):
    p, snap = good_run
    p.write_run("husky", HUSKY_RUN.format(bag="test1.bag").replace("gnss: /fix", "gnss: /imu/data"))
    line = one_line_error(*p.cli("run", "husky")[::2])
    assert "sensor_msgs/msg/Imu" in line and "NavSatFix" in line
    assert p.snapshot("husky") == snap


@pytest.mark.parametrize("name", ["../x", "a/b", "", "x y", "..", "run;rm"])
def test_invalid_run_name(project, name):
    line = one_line_error(*project.cli("run", name)[::2])
    assert "invalid run name" in line
    assert not (project.root / "data").exists()


def test_unknown_config_key(good_run):
    p, snap = good_run
    p.write_run("husky", HUSKY_RUN.format(bag="test1.bag") + "  min_displacment_m: 2.0\n")
    line = one_line_error(*p.cli("run", "husky")[::2])
    assert "data/runs/husky.yaml" in line and "georef.min_displacment_m" in line and "unknown key" in line
    assert p.snapshot("husky") == snap


def test_bad_config_value_names_key_and_value(good_run):
    p, snap = good_run
    p.write_run("husky", HUSKY_RUN.format(bag="test1.bag").replace("rotation: yaw", "rotation: sideways"))
    line = one_line_error(*p.cli("run", "husky")[::2])
    assert "georef.rotation" in line and "'sideways'" in line
    assert p.snapshot("husky") == snap


def test_missing_run_config(project):
    line = one_line_error(*project.cli("run", "nosuchrun")[::2])
    assert "data/runs/nosuchrun.yaml" in line


def test_upstream_missing_names_the_command(husky_project):
    p = husky_project
    line = one_line_error(*p.cli("run", "husky", "--only", "georef")[::2])
    assert "ingest.gnss" in line and "orchard run husky --until ingest" in line


def test_bag_without_gnss_fix_is_a_clear_error(husky_project, tmp_path):
    """A bag whose fixes all have status -1 (no fix) stops georef with a message, keeping ingest."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    NavSatFix, NavSatStatus = ts.types["sensor_msgs/msg/NavSatFix"], ts.types["sensor_msgs/msg/NavSatStatus"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    import numpy as np

    bag = husky_project.root / "data" / "raw" / "nofix" / "nofix.bag"
    bag.parent.mkdir(parents=True)
    with Writer(bag) as w:
        c = w.add_connection("/fix", NavSatFix.__msgtype__, typestore=ts)
        for i in range(20):
            t = 1_700_000_000_000_000_000 + i * 200_000_000
            msg = NavSatFix(Header(i, Time(t // 10**9, t % 10**9), "gps"),
                            NavSatStatus(-1, 1), 10.0, 20.0, 5.0, np.zeros(9), 0)
            w.write(c, t, ts.serialize_ros1(msg, NavSatFix.__msgtype__))
    husky_project.write_run("nofix", "ingest:\n  source:\n    kind: bag\n    paths: [nofix.bag]\n"
                                     "    topics: {gnss: /fix}\n")
    line = one_line_error(*husky_project.cli("run", "nofix")[::2])
    assert "stage georef" in line and "no valid GNSS fix among 20 fixes" in line
    assert (husky_project.stage_dir("nofix", "ingest") / "manifest.json").is_file()
    shutil.rmtree(bag.parent)
