"""Freshness: nothing reruns when nothing changed; a parameter change reruns its stage and dependents only."""

from __future__ import annotations

import pytest

from tests.conftest import HUSKY_RUN


def builds(p, run="husky"):
    return {s: p.manifest(run, s)["build"] for s in ("ingest", "georef")}


def test_rerun_with_nothing_changed_does_no_work(husky_project):
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    before = builds(p)
    snap = p.snapshot("husky")
    rc, out, _ = p.cli("run", "husky")
    assert rc == 0
    assert "0 stage(s) ran" in out
    assert builds(p) == before
    assert p.snapshot("husky") == snap
    rc, out, _ = p.cli("status", "husky")
    # ingest, georef and placerec (which records that the husky run has no LiDAR scans) are the stages it uses
    assert out.count("up to date") == 3


def test_georef_parameter_change_reruns_georef_only(husky_project):
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    before = builds(p)
    p.write_run("husky", HUSKY_RUN.format(bag="test1.bag") + "  min_displacement_m: 2.0\n")
    rc, out, _ = p.cli("status", "husky")
    assert "parameters changed: min_displacement_m" in out
    assert p.cli("run", "husky")[0] == 0
    after = builds(p)
    assert after["ingest"] == before["ingest"]
    assert after["georef"] != before["georef"]
    assert p.manifest("husky", "georef")["params"]["min_displacement_m"] == 2.0


@pytest.mark.fault(item=14, case="forced ingest alone -> georef stale until rerun")
def test_forced_ingest_leaves_georef_stale_until_rerun(husky_project):
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    before = builds(p)
    assert p.cli("run", "husky", "--force", "--only", "ingest")[0] == 0
    mid = builds(p)
    assert mid["ingest"] != before["ingest"]
    assert mid["georef"] == before["georef"]
    rc, out, _ = p.cli("status", "husky")
    assert "stale (input ingest.gnss was rebuilt)" in out
    # the georef manifest still records the ingest build it was made from
    assert p.manifest("husky", "georef")["inputs"]["gnss"]["build"] == before["ingest"]
    assert p.cli("run", "husky")[0] == 0
    after = builds(p)
    assert after["ingest"] == mid["ingest"] and after["georef"] != mid["georef"]
    assert p.manifest("husky", "georef")["inputs"]["gnss"]["build"] == mid["ingest"]


@pytest.mark.fault(item=0, case="an artifact edited on disk -> the stage shows stale")
def test_modified_output_is_detected_without_hashing_and_by_verify(husky_project):
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    f = p.stage_dir("husky", "georef") / "georef.json"
    data = f.read_bytes()
    f.write_bytes(data.replace(b"{", b"{ ", 1))  # size changes: caught by the size/mtime check
    assert "output georef was modified" in p.cli("status", "husky")[1]
    assert p.cli("run", "husky")[0] == 0
    assert "up to date" in p.cli("status", "husky", "--verify")[1]


def test_ingest_deterministic_across_forced_reruns(husky_project):
    p = husky_project
    assert p.cli("run", "husky")[0] == 0
    m1 = p.manifest("husky", "ingest")["outputs"]
    assert p.cli("run", "husky", "--force")[0] == 0
    m2 = p.manifest("husky", "ingest")["outputs"]
    assert {k: v["hash"] for k, v in m1.items()} == {k: v["hash"] for k, v in m2.items()}
