"""Fault cases of the block layout file: a run pointed at an unusable planting plan stops at the yield stage with
a one-line error and exit 1, and leaves every earlier artifact and deliverable byte-identical."""

from __future__ import annotations

import shutil

import pytest

from tests.conftest import ROOT, Project

pytestmark = pytest.mark.slow  # one tiny DAG through the CLI (a minute and more)

TINY = (ROOT / "data" / "runs" / "tiny.yaml").read_text()


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    from pipeline.cli import main

    root = tmp_path_factory.mktemp("layout-faults") / "proj"
    (root / "data" / "runs").mkdir(parents=True)
    shutil.copy(ROOT / "data" / "runs" / "tiny.yaml", root / "data" / "runs" / "tiny.yaml")
    assert main(["-q", "run", "tiny", "--root", str(root)]) == 0
    return root


def _reports(root) -> dict[str, bytes]:
    base = root / "reports" / "tiny"
    return {p.name: p.read_bytes() for p in sorted(base.iterdir()) if p.is_file()}


def _run_with_layout(tiny_root, capsys, csv_text: str, name: str):
    p = Project(tiny_root, capsys)
    raw = tiny_root / "data" / "raw" / "tiny"
    raw.mkdir(parents=True, exist_ok=True)
    (raw / name).write_text(csv_text)
    before, reports = p.snapshot("tiny"), _reports(tiny_root)
    p.write_run("tiny", TINY + f"yieldmap:\n  rows:\n    layout: {name}\n")
    try:
        rc, out, err = p.cli("run", "tiny")
    finally:
        p.write_run("tiny", TINY)
    return rc, err, before == p.snapshot("tiny") and reports == _reports(tiny_root)


def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert "Traceback" not in err
    return lines[-1]


@pytest.mark.fault(item=0, case="layout CSV without coordinate columns -> one-line error naming file and columns, "
                                "exit 1")
def test_a_layout_csv_without_coordinates_stops_the_yield_stage(tiny_root, capsys):
    rc, err, same = _run_with_layout(tiny_root, capsys, "row,tree,lon\n1,1,0\n", "nocoords.csv")
    assert rc == 1 and same
    assert "nocoords.csv: needs columns 'x', 'y'" in _one_line(err)


@pytest.mark.fault(item=0, case="layout CSV with text in a coordinate -> one-line error naming line and column, "
                                "exit 1")
def test_a_layout_csv_with_a_non_numeric_coordinate_stops_the_yield_stage(tiny_root, capsys):
    rc, err, same = _run_with_layout(tiny_root, capsys, "row,tree,x,y\n1,1,east,0\n", "text.csv")
    assert rc == 1 and same
    assert "text.csv: line 2: column 'x' = 'east' is not a number" in _one_line(err)
