"""The import contracts of pyproject.toml ([tool.importlinter]) hold: imports point pipeline -> stages -> schemas."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_lint_imports_keeps_every_contract():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    # the console script beside this interpreter, so the suite checks the same environment it runs in
    lint = Path(sys.executable).with_name("lint-imports")
    res = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"lint-imports found broken import contracts:\n{res.stdout[-4000:]}{res.stderr[-2000:]}"


def test_every_stage_package_is_under_the_contracts():
    """A new stage package joins the independence and shared-layer contracts (they list packages by name)."""
    contracts = {c["id"]: c for c in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]}
    packages = {f"stages.{p.name}" for p in (ROOT / "stages").iterdir()
                if (p / "__init__.py").is_file() and p.name != "common"}
    assert set(contracts["stages-independent"]["modules"]) == packages
    assert set(contracts["shared-below-stages"]["forbidden_modules"]) == packages
