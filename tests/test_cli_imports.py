"""The CLI's bookkeeping commands import only what they need: the engine, the configs and the schemas.

A no-op rerun and ``orchard status`` check freshness from manifests and file stats; loading SciPy, Dask,
matplotlib or torch for that is what made them take seconds. Each check runs the CLI in a fresh interpreter
and reads its ``sys.modules`` (no timing: the shared test machine's load would make a timed test flaky).
"""

from __future__ import annotations

import shutil

from tests.conftest import HEAVY, ROOT, cli_modules


def test_status_imports_no_stage_library(tmp_path):
    (tmp_path / "data" / "runs").mkdir(parents=True)
    shutil.copy(ROOT / "data" / "runs" / "tiny.yaml", tmp_path / "data" / "runs" / "tiny.yaml")
    rc, modules = cli_modules("status", "tiny", "--root", str(tmp_path), cwd=tmp_path)
    assert rc == 0
    assert modules & set(HEAVY) == set()
    assert {"pydantic", "pipeline", "stages"} <= modules  # the probe saw the CLI's imports


def test_stages_and_config_import_no_stage_library(tmp_path):
    (tmp_path / "data" / "runs").mkdir(parents=True)
    shutil.copy(ROOT / "data" / "runs" / "tiny.yaml", tmp_path / "data" / "runs" / "tiny.yaml")
    for cmd in (("stages", "tiny"), ("config", "tiny")):
        rc, modules = cli_modules(*cmd, "--root", str(tmp_path), cwd=tmp_path)
        assert rc == 0, cmd
        assert modules & set(HEAVY) == set(), cmd
