"""One process at a time runs or cleans a run; status shows everything built from a stale stage as stale."""

from __future__ import annotations

import json

import pytest

from pipeline.lock import lock_path, run_lock
from pipeline.runs import RunPaths
from tests.conftest import Project

TINY_GEOREF_ONLY = "ingest:\n  source:\n    kind: synthetic\n"


@pytest.mark.fault(item=3, case="a second run or clean during a run -> one line naming pid and start, exit 1")
def test_a_second_run_fails_at_once_naming_the_holder(husky_project: Project):
    p = husky_project
    before = p.snapshot("husky") if (p.root / "data" / "artifacts" / "husky").exists() else {}
    with run_lock(RunPaths(p.root, "husky"), "run"):
        holder = json.loads(lock_path(RunPaths(p.root, "husky")).read_text())
        rc, _, err = p.cli("run", "husky")
        assert rc == 1 and err.count("\n") == 1
        assert f"pid {holder['pid']}" in err and holder["started_at"] in err and "busy" in err
        rc, _, err = p.cli("clean", "husky")
        assert rc == 1 and "busy" in err
        rc, out, _ = p.cli("status", "husky")  # status takes no lock
        assert rc == 0
    after = p.snapshot("husky") if (p.root / "data" / "artifacts" / "husky").exists() else {}
    assert after == before


@pytest.mark.fault(item=3, case="the lock holder crashes -> the lock is released")
def test_the_lock_is_released_when_the_holder_ends(husky_project: Project):
    p = husky_project
    with pytest.raises(RuntimeError):
        with run_lock(RunPaths(p.root, "husky"), "run"):
            raise RuntimeError("the holder crashes")
    assert p.cli("run", "husky", "--only", "ingest")[0] == 0


@pytest.mark.fault(item=14, case="one-stage rerun -> downstream shown stale, deliverables named older")
def test_stages_built_from_a_stale_stage_are_stale_and_a_partial_run_says_so(husky_project: Project):
    """After rerunning ingest alone, georef is stale (its input was rebuilt); a stage downstream of a stale
    one would be 'upstream ... is stale'; the command ends by saying the deliverables are older."""
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    rc, out, _ = p.cli("run", "husky", "--only", "ingest", "--force")
    assert rc == 0 and "not up to date: georef (input ingest.gnss was rebuilt)" in out
    assert "are from an older build" in out
