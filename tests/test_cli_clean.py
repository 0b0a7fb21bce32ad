"""`orchard clean RUN --stage S` deletes only that stage's folder of that run, whatever S is."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.cli import main
from pipeline.graph import DAG

RUN_YAML = "ingest:\n  source:\n    kind: synthetic\n"


def _project(root: Path) -> None:
    """A run ``demo`` with a file in every stage folder and in its reports, beside another run and a file."""
    (root / "data" / "runs").mkdir(parents=True)
    (root / "data" / "runs" / "demo.yaml").write_text(RUN_YAML)
    for stage in DAG.specs:
        (root / "data" / "artifacts" / "demo" / stage).mkdir(parents=True)
        (root / "data" / "artifacts" / "demo" / stage / "x.json").write_text("{}")
    for other in ("data/artifacts/other/ingest", "reports/demo", "reports/other", "outside"):
        (root / other).mkdir(parents=True, exist_ok=True)
        (root / other / "keep.txt").write_text(other)


def _files(root: Path) -> dict[str, str]:
    """Every file but the run locks (clean takes the run's lock, which leaves its lock file)."""
    return {str(p.relative_to(root)): p.read_text() for p in sorted(root.rglob("*"))
            if p.is_file() and ".locks" not in p.parts}


@pytest.mark.fault(item=1, case="clean --stage <any string> -> nothing outside the run's folders changes")
@settings(max_examples=60, deadline=None, derandomize=True)
@given(stage=st.one_of(st.sampled_from(["..", "../other", "/", "/tmp", "ingest/..", "../../outside", ".", "",
                                        "yield", "sim", "georef"]), st.text(max_size=20)))
def test_clean_touches_nothing_outside_the_named_stage(stage):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "proj"
        _project(root)
        before = _files(root)
        rc = main(["-q", "clean", "demo", "--stage", stage, "--root", str(root)])
        after = _files(root)
        gone = set(before) - set(after)
        if rc == 0:
            name = DAG.resolve(stage)
            assert gone == {f"data/artifacts/demo/{name}/x.json"}
        else:
            assert rc == 1 and not gone
        assert all(after[k] == before[k] for k in after)
        shutil.rmtree(root)


@pytest.mark.fault(item=1, case="clean --stage ../other -> one line naming the stages, exit 1")
def test_an_unknown_stage_is_one_line_naming_the_stages(project):
    _project(project.root)
    rc, _, err = project.cli("clean", "demo", "--stage", "../other")
    assert rc == 1 and err.count("\n") == 1 and "unknown stage '../other'" in err
