"""Issue 17, item 7: inputs and conditions that gave tracebacks are one line with a meaningful exit status: 1 for a
known error, 130 for an interrupt (2, a bug, is tested in tests/test_bad_input.py); nothing earlier changes."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys

import pytest

from tests.conftest import ROOT, Project
from tests.faults.conftest import Done, one_line


def _bag_case(done: Done, bag: str) -> str:
    done.husky(bag=bag)
    return one_line(*done.p.cli("run", "husky")[::2])


@pytest.mark.fault(item=7, case="an empty folder given as the bag -> one line: not a ROS 2 bag")
def test_empty_folder_as_bag(done: Done):
    (done.p.root / "data" / "raw" / "husky" / "empty").mkdir()
    assert "holding metadata.yaml" in _bag_case(done, "empty")
    assert done.unchanged()


@pytest.mark.fault(item=7, case="a bag file without the .bag suffix -> one line naming the suffix")
def test_bag_without_suffix(done: Done):
    raw = done.p.root / "data" / "raw" / "husky"
    shutil.copy(raw / "test1.bag", raw / "test1.dat")
    line = _bag_case(done, "test1.dat")
    assert "test1.dat" in line and "not a bag file name" in line and "'.dat'" in line
    assert done.unchanged()


@pytest.mark.fault(item=7, case="/dev/zero as the bag -> one line: a character device (never read)")
def test_dev_zero_as_bag(done: Done):
    line = _bag_case(done, "/dev/zero")
    assert "/dev/zero" in line and "character device" in line
    assert done.unchanged()


@pytest.mark.fault(item=7, case="a FIFO as the bag -> one line at once, no hang")
def test_fifo_as_bag_does_not_hang(done: Done):
    fifo = done.p.root / "data" / "raw" / "husky" / "pipe.bag"
    os.mkfifo(fifo)
    done.husky(bag="pipe.bag")
    # a subprocess, so a hang is a failed test (timeout) rather than a stuck session; its start-up costs ~3 s
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "pipeline.cli", "run", "husky", "--root", str(done.p.root)],
                         capture_output=True, text=True, timeout=120, env=env, cwd=ROOT, check=False)
    line = one_line(res.returncode, res.stderr)
    assert "pipe.bag" in line and "FIFO" in line
    assert done.unchanged()


@pytest.mark.fault(item=7, case="a pose stamp of 1e23 ns in a folder CSV -> one line: not a stamp")
def test_stamp_beyond_int64(project: Project):
    rec = project.root / "data" / "raw" / "f" / "rec"
    (rec / "frames").mkdir(parents=True)
    (rec / "intrinsics.txt").write_text("256 256 128 80 256 160\n")
    (rec / "poses.csv").write_text("timestamp_ns,tx,ty,tz,qx,qy,qz,qw\n" + "1" + "0" * 23 + ",0,0,0,0,0,0,1\n")
    project.write_run("f", "ingest:\n  source:\n    kind: folder\n    root: rec\n    gnss_csv: null\n")
    line = one_line(*project.cli("run", "f", "--only", "ingest")[::2])
    assert "poses.csv:2" in line and "'timestamp_ns'" in line and "is not a stamp" in line
    assert not (project.stage_dir("f", "ingest") / "manifest.json").exists()


@pytest.mark.fault(item=7, case="a frame file named with a 25-digit stamp -> one line: not a stamp")
def test_frame_stamp_beyond_int64(project: Project):
    rec = project.root / "data" / "raw" / "f" / "rec"
    (rec / "frames").mkdir(parents=True)
    (rec / "frames" / ("9" * 25 + ".jpg")).write_bytes(b"\xff\xd8")
    (rec / "intrinsics.txt").write_text("256 256 128 80 256 160\n")
    (rec / "poses.csv").write_text("timestamp_ns,tx,ty,tz,qx,qy,qz,qw\n")
    project.write_run("f", "ingest:\n  source:\n    kind: folder\n    root: rec\n    gnss_csv: null\n")
    line = one_line(*project.cli("run", "f", "--only", "ingest")[::2])
    assert "frame file name must be its stamp" in line


@pytest.mark.fault(item=7, case="a 300-character run name -> one line: at most 100 characters")
def test_long_run_name(project: Project):
    line = one_line(*project.cli("run", "r" * 300)[::2])
    assert "invalid run name" in line and "300 characters" in line and len(line) < 200
    assert not (project.root / "data").exists()


CONFIG_TEXT_CASES = [
    ("5000-deep YAML nesting -> one line: nested too deep", ("[" * 5000 + "]" * 5000).encode(),
     ("nested deeper than 64",)),
    ("a UTF-16 config -> one line: save it as UTF-8", "georef:\n  min_status: 0\n".encode("utf-16"), ("UTF-16",)),
    ("an invalid-UTF-8 config -> one line naming the byte", b"georef:\n  min_status: 0 # \xff\xfe\xfa\n",
     ("not UTF-8", "byte 26 (0xff)")),
    ("a config larger than 256 kB -> one line", b"# " + b"x" * 300_000 + b"\n", ("larger than 256 kB",)),
]


@pytest.mark.parametrize("text,data,fragments", [
    pytest.param(t, d, f, id=t.split(" ->")[0], marks=pytest.mark.fault(item=7, case=t))
    for t, d, f in CONFIG_TEXT_CASES])
def test_unreadable_config(done: Done, text, data, fragments):
    (done.p.root / "data" / "runs" / "husky.yaml").write_bytes(data)
    for command in ("run", "status", "config"):
        line = one_line(*done.p.cli(command, "husky")[::2])
        assert "data/runs/husky.yaml" in line and all(f in line for f in fragments), line
        assert len(line) < 300
    assert done.unchanged()


OPTION_CASES = [
    ("--workers -3 -> one line, exit 1", ["--workers", "-3"], ("--workers", "at least 1, got -3")),
    ("--workers x -> one line, exit 1", ["--workers", "x"], ("--workers", "'x' is not an integer")),
    ("--scheduler bogus -> one line, exit 1", ["--scheduler", "bogus"], ("--scheduler", "'bogus' is neither")),
    ("an unknown option -> one line, exit 1 (not argparse's 2)", ["--fast"], ("unrecognized arguments: --fast",)),
]


@pytest.mark.parametrize("text,args,fragments", [
    pytest.param(t, a, f, id=t.split(" ->")[0], marks=pytest.mark.fault(item=7, case=t)) for t, a, f in OPTION_CASES])
def test_malformed_option(done: Done, text, args, fragments):
    line = one_line(*done.p.cli("run", "husky", *args)[::2])
    assert all(f in line for f in fragments), line
    assert done.unchanged()


@pytest.mark.fault(item=7, case="an unreachable tcp:// scheduler -> one line within the connect timeout")
def test_unreachable_scheduler(done: Done):
    import dask
    import distributed  # noqa: F401  (its config defaults must exist before the override, or leaving the
    # override would delete the whole 'distributed' section that the import adds inside it)

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):  # Dask's own setting bounds the wait
        line = one_line(*done.p.cli("run", "husky", "--force", "--scheduler", "tcp://127.0.0.1:9")[::2])
    assert "cannot reach the Dask scheduler tcp://127.0.0.1:9 within 1s" in line
    assert done.unchanged()


def _failing_writes(monkeypatch, exc: BaseException) -> None:
    """Every table a stage writes fails with ``exc`` (a full disk, a read-only file system, Ctrl-C)."""
    from pipeline.store import Staging

    def fail(self, name, *args, **kwargs):
        (self.dir / f"{name}.parquet").write_bytes(b"PAR1 half")  # what a full disk leaves: part of a file
        raise exc

    monkeypatch.setattr(Staging, "append_table", fail)
    monkeypatch.setattr(Staging, "write_table", fail)


@pytest.mark.parametrize("code,text", [
    pytest.param(errno.ENOSPC, "No space left on device", id="ENOSPC",
                 marks=pytest.mark.fault(item=7, case="ENOSPC during a stage -> one line, artifacts kept")),
    pytest.param(errno.EROFS, "Read-only file system", id="EROFS",
                 marks=pytest.mark.fault(item=7, case="read-only file system during a stage -> one line, kept")),
])
def test_disk_fails_during_a_stage(done: Done, monkeypatch, code, text):
    _failing_writes(monkeypatch, OSError(code, text, "data/artifacts/husky/.staging/x/imu.parquet"))
    line = one_line(*done.p.cli("run", "husky", "--force")[::2])
    assert f"stage ingest: {text}: data/artifacts/husky/.staging/x/imu.parquet" in line
    assert "previous artifacts are unchanged" in line
    assert done.unchanged()  # nor a staging folder left


@pytest.mark.fault(item=7, case="Ctrl-C during a stage -> exit 130, one line, artifacts kept")
def test_interrupt_during_a_stage(done: Done, monkeypatch):
    _failing_writes(monkeypatch, KeyboardInterrupt())
    line = one_line(*done.p.cli("run", "husky", "--force")[::2], code=130)
    assert "interrupted" in line
    assert done.unchanged()


@pytest.mark.fault(item=7, case="read-only project (the lock cannot be created) -> one line, exit 1")
def test_read_only_lock_folder(done: Done, monkeypatch):
    import pipeline.lock

    real = os.open

    def ro_open(path, flags, *args):
        if str(path).endswith(".lock"):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real(path, flags, *args)

    monkeypatch.setattr(pipeline.lock.os, "open", ro_open)
    line = one_line(*done.p.cli("run", "husky", "--force")[::2])
    assert "Read-only file system" in line and "husky.lock" in line
    assert done.unchanged()


@pytest.mark.parametrize("text,args,fragment", [
    pytest.param(t, a, f, id=t.split(" ->")[0], marks=pytest.mark.fault(item=7, case=t)) for t, a, f in [
        ("sim --workers -3 -> one line, exit 1, nothing written", ["--workers", "-3"], "at least 0, got -3"),
        ("sim --fps nan -> one line, exit 1, nothing written", ["--fps", "nan"], "finite"),
    ]])
def test_malformed_sim_option(project: Project, text, args, fragment):
    from pipeline.cli import main

    out = project.root / "twin"
    rc = main(["sim", "tiny", "--out", str(out), *args])  # sim takes no --root
    assert fragment in one_line(rc, project.capsys.readouterr().err)
    assert not out.exists()


@pytest.mark.fault(item=7, case="a file given as the folder source's root -> one line: must be a folder")
def test_file_as_folder_root(project: Project):
    raw = project.root / "data" / "raw" / "f"
    raw.mkdir(parents=True)
    (raw / "rec").write_text("not a folder")
    project.write_run("f", "ingest:\n  source:\n    kind: folder\n    root: rec\n")
    line = one_line(*project.cli("run", "f", "--only", "ingest")[::2])
    assert "rec" in line and "must be a folder" in line
    assert not (project.root / "data" / "artifacts" / "f" / "ingest").exists()
