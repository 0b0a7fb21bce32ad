"""Place recognition's bad input: a run without LiDAR, a reference run that does not exist or has no index."""

from __future__ import annotations

import json

import pytest

TINY = """
simulate:
  preset: tiny
ingest:
  source:
    kind: synthetic
placerec:
  reference_run: {ref}
"""


def _one_line_error(rc: int, err: str, *needles: str) -> None:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 1 and len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.fault(item=0, case="placerec.reference_run names no run -> one-line error, nothing written")
def test_reference_run_that_does_not_exist(project):
    project.write_run("later", TINY.format(ref="nosuchrun"))
    rc, _, err = project.cli("run", "later")
    _one_line_error(rc, err, "reference run 'nosuchrun' does not exist", "placerec.reference_run")
    assert not (project.root / "data" / "artifacts" / "later").exists()


@pytest.mark.fault(item=0, case="placerec.reference_run has no index yet -> one-line error, nothing written")
def test_reference_run_without_index(project):
    project.write_run("first", TINY.format(ref="null"))
    project.write_run("later", TINY.format(ref="first"))
    before = project.snapshot("first")
    rc, _, err = project.cli("run", "later")
    _one_line_error(rc, err, "reference run 'first' has no place-recognition index", "orchard run first")
    assert not (project.root / "data" / "artifacts" / "later").exists()
    assert project.snapshot("first") == before


@pytest.mark.fault(item=0, case="placerec.reference_run is the run itself -> one-line error")
def test_reference_run_is_itself(project):
    project.write_run("later", TINY.format(ref="later"))
    rc, _, err = project.cli("run", "later")
    _one_line_error(rc, err, "names the run itself")


@pytest.mark.fault(item=0, case="a recording without LiDAR -> placerec says it needs LiDAR, the DAG runs on")
def test_run_without_lidar_runs_on(husky_project, caplog):
    rc, _, err = husky_project.cli("run", "husky")
    assert rc == 0, err
    msgs = [r.getMessage() for r in caplog.records if "needs LiDAR" in r.getMessage()]
    assert len(msgs) == 1 and "\n" not in msgs[0]
    rep = json.loads((husky_project.stage_dir("husky", "placerec") / "placerec_report.json").read_text())
    assert rep["keyframes"] == 0 and rep["skipped"] == msgs[0]
    # the stages after it ran too (georef is upstream; placerec is not on the way to anything that stopped)
    assert (husky_project.stage_dir("husky", "georef") / "manifest.json").is_file()
