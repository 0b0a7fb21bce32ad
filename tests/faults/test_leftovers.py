"""Issue 17, item 12: nothing a killed or failed run started outlives it: render workers die with their parent,
staging folders and half-published deliverables are cleared at the next run (under the lock), and a full disk
while publishing leaves no hidden temporary file in reports/."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.faults.conftest import Done, one_line

_POOL_SCRIPT = """
import multiprocessing as mp, os, sys, time
from concurrent.futures import ProcessPoolExecutor
from sim.studio import exit_with_parent

if __name__ == "__main__":
    pool = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), initializer=exit_with_parent,
                               initargs=(os.getpid(), 0.1))
    [f.result() for f in [pool.submit(time.sleep, 0.5) for _ in range(2)]]  # both workers started
    busy = [pool.submit(time.sleep, 90) for _ in range(2)]  # busy workers outlive a killed parent by themselves
    time.sleep(0.5)
    print(" ".join(str(p) for p in pool._processes), flush=True)
    time.sleep(120)
"""


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (an orphan's zombie waits for a reaper)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.fault(item=12, case="kill -9 of the parent -> its render workers exit too")
def test_render_workers_die_with_their_parent():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    parent = subprocess.Popen([sys.executable, "-c", _POOL_SCRIPT], stdout=subprocess.PIPE, text=True, env=env,
                              cwd=ROOT)
    try:
        workers = [int(p) for p in parent.stdout.readline().split()]
        assert len(workers) == 2 and all(_alive(p) for p in workers)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
        # the workers poll their parent every 0.1 s; 30 s is the bound of a loaded CI machine, not a timing
        deadline = time.monotonic() + 30
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in workers)
    finally:
        parent.kill()


@pytest.mark.fault(item=12, case="the studio's pool passes its pid to every worker's initialiser")
def test_the_studio_pool_watches_its_parent(monkeypatch):
    from sim import studio

    seen = {}

    class FakePool:
        def __init__(self, workers, mp_context, initializer, initargs):
            seen["initializer"], seen["initargs"] = initializer, initargs

        def submit(self, fn, c):
            return None

    monkeypatch.setattr("concurrent.futures.ProcessPoolExecutor", FakePool)
    world = type("W", (), {"params": "params", "seed": 3})()
    studio.ChunkRenderer(world, [], workers=2).__enter__()
    assert seen["initializer"] is studio._init_worker and seen["initargs"] == ("params", 3, os.getpid())


@pytest.mark.fault(item=12, case="staging and publish temps of a killed run -> removed by the next run")
def test_leftovers_of_a_killed_run_are_cleared(done: Done):
    art, rep = done.p.root / "data" / "artifacts" / "husky", done.p.root / "reports" / "husky"
    stale = art / ".staging" / "ingest-0123456789ab"
    (stale / "work").mkdir(parents=True)
    (stale / "frames.parquet").write_bytes(b"PAR1 half")
    rep.mkdir(parents=True, exist_ok=True)
    (rep / ".yield_map.kml.tmp-1a2b3c4d").write_text("<kml half")
    assert len(done.leftovers()) == 2
    rc, _, err = done.p.cli("run", "husky")
    assert rc == 0, err
    assert done.leftovers() == [] and done.unchanged()


@pytest.mark.fault(item=12, case="ENOSPC while publishing a deliverable -> one line, no .*.tmp-* in reports/")
def test_full_disk_while_publishing_leaves_no_temporary_file(done: Done, monkeypatch):
    import shutil

    from tests.worlds.deliver import dag_with_deliver

    monkeypatch.setattr("pipeline.graph.DAG", dag_with_deliver())
    rc, _, err = done.p.cli("run", "husky", "--only", "deliver")
    assert rc == 0, err
    note = done.p.root / "reports" / "husky" / "note.txt"
    published = note.read_bytes()

    def full_disk(src, dst, **kwargs):
        Path(dst).write_bytes(Path(src).read_bytes()[:3])  # part of the file, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(shutil, "copy2", full_disk)
    line = one_line(*done.p.cli("run", "husky", "--only", "deliver", "--force")[::2])
    assert "stage deliver" in line and "publishing note.txt into reports/husky/ failed: No space left" in line
    assert done.leftovers() == [] and note.read_bytes() == published
    # the stage committed before publishing failed; every other stage's artifacts are as they were
    assert {k: v for k, v in done.p.snapshot("husky").items() if not k.startswith("deliver/")} == done.before
    monkeypatch.undo()  # the disk has room again, and the real DAG is back: deliver is declared again below
    monkeypatch.setattr("pipeline.graph.DAG", dag_with_deliver())
    assert done.p.cli("run", "husky", "--only", "deliver")[0] == 0
    committed = done.p.stage_dir("husky", "deliver") / done.p.manifest("husky", "deliver")["outputs"]["note"]["file"]
    assert note.stat().st_mtime_ns == committed.stat().st_mtime_ns  # the next run published the committed note
