"""Stage code versions follow imports: an edit to any module a stage reaches makes that stage, and only the
stages that reach it, stale. Checked on a copy of the source tree, so nothing here edits the project."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.codehash import code_version, stage_sources
from pipeline.graph import DAG
from tests.conftest import ROOT

PACKAGES = ("pipeline", "stages", "schemas", "sim")


@pytest.fixture
def src(tmp_path) -> Path:
    """A copy of the project's packages (sources only)."""
    for p in PACKAGES:
        shutil.copytree(ROOT / p, tmp_path / p, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _versions(root: Path) -> dict[str, str]:
    return {n: code_version(s.module, root) for n, s in DAG.specs.items()}


def _touch(path: Path) -> None:
    path.write_text(path.read_text() + "\n# edited\n")


def test_a_copy_has_the_same_versions_as_the_project(src):
    """Versions hash relative paths and contents, so an unchanged copy is up to date with the project."""
    assert _versions(src) == _versions(ROOT)


@pytest.mark.parametrize("shared", ["stages/common/interp.py", "schemas/table.py", "stages/config.py"])
def test_an_edit_to_the_shared_layer_makes_every_stage_stale(src, shared):
    before = _versions(src)
    _touch(src / shared)
    after = _versions(src)
    assert {n for n in before if before[n] != after[n]} == set(DAG.specs)


def test_an_edit_to_one_stage_package_makes_only_that_stage_stale(src):
    """Stage packages do not import each other (the import-linter contract), so an edit inside one
    reaches that stage alone; refine once missed edits to stages/triangulate, which it imported."""
    before = _versions(src)
    _touch(src / "stages" / "triangulate" / "config.py")
    after = _versions(src)
    assert {n for n in before if before[n] != after[n]} == {"triangulate"}


def test_the_twin_package_counts_for_the_simulate_stage_only(src):
    before = _versions(src)
    _touch(src / "sim" / "params.py")
    after = _versions(src)
    assert {n for n in before if before[n] != after[n]} == {"simulate"}


def test_imports_inside_functions_are_followed(src):
    """A stage that imports a project package only inside a function still depends on it."""
    stage = src / "stages" / "report" / "late.py"
    stage.write_text("def f():\n    from sim import params\n    return params\n")
    files = {p.relative_to(src).as_posix() for p in stage_sources("stages.report", src)}
    assert "sim/params.py" in files


def test_moving_a_file_between_packages_changes_the_version(src):
    before = code_version("stages.georef", src)
    (src / "stages" / "common" / "interp.py").rename(src / "stages" / "common" / "interp2.py")
    assert code_version("stages.georef", src) != before
