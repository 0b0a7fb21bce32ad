"""Bad input gets one clear line and exit code 1, and nothing already written is damaged.

One table of cases: what is broken (a function that breaks it in the project and returns the CLI
arguments to run) -> the fragments the one error line must contain.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from tests.conftest import HUSKY_RUN, Project


def one_line_error(rc: int, err: str) -> str:
    assert rc == 1
    lines = [ln for ln in err.strip().splitlines() if not ln[:2].isdigit()]  # drop log lines (HH:MM:SS ...)
    assert len(lines) == 1, err
    assert lines[0].startswith("orchard: error: ")
    assert "Traceback" not in err
    return lines[0]


def _husky(p: Project, bag: str = "test1.bag", old: str = "", new: str = "", extra: str = "") -> list[str]:
    """Rewrite run ``husky`` reading ``bag`` with ``old`` replaced by ``new`` and ``extra`` appended."""
    p.write_run("husky", HUSKY_RUN.format(bag=bag).replace(old, new) + extra)
    return ["run", "husky"]


def _cut_bag(p: Project) -> list[str]:
    src = p.root / "data" / "raw" / "husky" / "test1.bag"
    src.with_name("cut.bag").write_bytes(src.read_bytes()[:700_000])
    return _husky(p, bag="cut.bag")


def _holed_bag(p: Project) -> list[str]:
    """A bag cut mid-way through its data but with its end (index) intact."""
    src = p.root / "data" / "raw" / "husky" / "test1.bag"
    data = bytearray(src.read_bytes())
    # zero a stretch of chunk data in the middle: the index is fine, the records are not
    mid = len(data) // 2
    data[mid:mid + 200_000] = bytes(200_000)
    src.with_name("holed.bag").write_bytes(bytes(data))
    return _husky(p, bag="holed.bag")


def _nofix_bag(p: Project) -> list[str]:
    """A bag whose 20 fixes all have status -1 (no fix), as run ``nofix``."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    NavSatFix, NavSatStatus = ts.types["sensor_msgs/msg/NavSatFix"], ts.types["sensor_msgs/msg/NavSatStatus"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    bag = p.root / "data" / "raw" / "nofix" / "nofix.bag"
    bag.parent.mkdir(parents=True)
    with Writer(bag) as w:
        c = w.add_connection("/fix", NavSatFix.__msgtype__, typestore=ts)
        for i in range(20):
            t = 1_700_000_000_000_000_000 + i * 200_000_000
            msg = NavSatFix(Header(i, Time(t // 10**9, t % 10**9), "gps"),
                            NavSatStatus(-1, 1), 10.0, 20.0, 5.0, np.zeros(9), 0)
            w.write(c, t, ts.serialize_ros1(msg, NavSatFix.__msgtype__))
    p.write_run("nofix", "ingest:\n  source:\n    kind: bag\n    paths: [nofix.bag]\n    topics: {gnss: /fix}\n")
    return ["run", "nofix"]


@dataclass(frozen=True)
class Case:
    """``breaks`` breaks the project and returns the CLI arguments; every entry of ``fragments`` must be in the
    error line (an inner tuple: one of its entries). ``after_good_run``: the husky run completes first and
    its artifacts must stay byte-identical; ``needs_bag``: the project holds the real Husky bag (skipped
    when absent); ``then``: what else must hold afterwards."""

    id: str
    breaks: Callable[[Project], list[str]]
    fragments: tuple
    after_good_run: bool = True
    needs_bag: bool = True
    then: Callable[[Project], bool] | None = None


def _no_data_written(p: Project) -> bool:
    return not (p.root / "data").exists()


def _ingest_kept(p: Project) -> bool:
    return (p.stage_dir("nofix", "ingest") / "manifest.json").is_file()


CASES = [
    Case("missing-bag-path", lambda p: _husky(p, bag="nowhere/test1.bag"),
         ("data/raw/husky/nowhere/test1.bag", "bag not found")),
    Case("truncated-bag", _cut_bag, ("cut.bag", ("damaged", "truncated", "corrupt"))),
    Case("bag-cut-inside-a-chunk", _holed_bag, ("holed.bag",)),
    Case("topic-absent-from-bag", lambda p: _husky(p, old="imu: /imu/data", new="imu: /imu/missing"),
         ("'/imu/missing'", "ingest.source.topics.imu", "/imu/data")),
    Case("topic-of-wrong-type", lambda p: _husky(p, old="gnss: /fix", new="gnss: /imu/data"),
         ("sensor_msgs/msg/Imu", "NavSatFix")),
    Case("unknown-config-key", lambda p: _husky(p, extra="  min_displacment_m: 2.0\n"),
         ("data/runs/husky.yaml", "georef.min_displacment_m", "unknown key")),
    Case("bad-config-value", lambda p: _husky(p, old="rotation: yaw", new="rotation: sideways"),
         ("georef.rotation", "'sideways'")),
    *(Case(f"invalid-run-name-{i}", lambda p, name=name: ["run", name], ("invalid run name",),
           after_good_run=False, needs_bag=False, then=_no_data_written)
      for i, name in enumerate(["../x", "a/b", "", "x y", "..", "run;rm"])),
    Case("missing-run-config", lambda p: ["run", "nosuchrun"], ("data/runs/nosuchrun.yaml",),
         after_good_run=False, needs_bag=False),
    Case("upstream-missing-names-the-command", lambda p: ["run", "husky", "--only", "georef"],
         ("ingest.gnss", "orchard run husky --until ingest"), after_good_run=False),
    Case("bag-without-gnss-fix", _nofix_bag, ("stage georef", "no valid GNSS fix among 20 fixes"),
         after_good_run=False, then=_ingest_kept),
]


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=pytest.mark.fault(
    item=0, case=f"{c.id} -> one line naming it, exit 1, earlier artifacts identical")) for c in CASES])
def test_bad_input_is_one_clear_line(case: Case, request):
    p = request.getfixturevalue("husky_project" if case.needs_bag else "project")
    if case.after_good_run:
        assert p.cli("run", "husky")[0] == 0
        snap = p.snapshot("husky")
    line = one_line_error(*p.cli(*case.breaks(p))[::2])
    for fragment in case.fragments:
        alternatives = (fragment,) if isinstance(fragment, str) else fragment
        assert any(a in line for a in alternatives), (fragment, line)
    if case.after_good_run:
        assert p.snapshot("husky") == snap
    if case.then is not None:
        assert case.then(p)


@pytest.mark.fault(item=7, case="an unexpected exception (a bug) -> its traceback and exit 2")
def test_a_bug_shows_its_traceback_and_exits_2(project, monkeypatch, capsys):
    """Known errors exit 1 with one line; anything else is a bug: its traceback and status 2."""
    import pipeline.cli as cli

    def broken(args):
        raise ZeroDivisionError("deliberate")

    monkeypatch.setattr(cli, "cmd_status", broken)
    rc = cli.main(["status", "demo", "--root", str(project.root)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" in err and "ZeroDivisionError: deliberate" in err and "internal error" in err
