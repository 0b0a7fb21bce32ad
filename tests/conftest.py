"""Shared fixtures: a throw-away project root, the CLI, the real sample data (skipped when absent), and the
synthetic worlds of tests/worlds that tests take as fixtures.

This is the rootdir conftest of the ``tests`` package (see tests/__init__.py for the import mode).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest


def field_docs(model) -> dict[str, str]:
    """The attribute docstrings of a pydantic model's fields (the string literal under each field), read from
    the source of the model and its bases. The models do not read them at import
    (``use_attribute_docstrings`` parses every class's source: a fifth of a no-op run's start-up), so the
    tests that require every field documented read them here."""
    import ast
    import inspect
    import textwrap

    from pydantic import BaseModel

    docs: dict[str, str] = {}
    for cls in reversed(model.__mro__):
        if cls is BaseModel or not (isinstance(cls, type) and issubclass(cls, BaseModel)):
            continue
        try:
            body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
        except (OSError, TypeError):
            continue
        for a, b in zip(body, body[1:]):
            if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr) \
                    and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str):
                docs[a.target.id] = b.value.value
    return docs

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
HUSKY_BAG = SHARED_DATA / "ros1_bag_robot_localization" / "test1.bag"


def shared_file(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real sample data not available at {path} (see ../shared/data/README.md)")
    return path


@pytest.fixture
def husky_bag() -> Path:
    return shared_file(HUSKY_BAG)


@dataclass
class Project:
    """A project root in a temporary folder, with helpers to write run configs and call the CLI."""

    root: Path
    capsys: pytest.CaptureFixture

    def write_run(self, name: str, text: str) -> Path:
        f = self.root / "data" / "runs" / f"{name}.yaml"
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
        return f

    def cli(self, *args: str) -> tuple[int, str, str]:
        from pipeline.cli import main

        self.capsys.readouterr()
        rc = main([*args, "--root", str(self.root)])
        out = self.capsys.readouterr()
        return rc, out.out, out.err

    def manifest(self, run: str, stage: str) -> dict:
        return json.loads((self.root / "data" / "artifacts" / run / stage / "manifest.json").read_text())

    def stage_dir(self, run: str, stage: str) -> Path:
        return self.root / "data" / "artifacts" / run / stage

    def snapshot(self, run: str) -> dict[str, bytes]:
        """Every file under the run's artifacts, by relative path (to prove nothing changed)."""
        base = self.root / "data" / "artifacts" / run
        return {str(p.relative_to(base)): p.read_bytes() for p in sorted(base.rglob("*")) if p.is_file()}


@pytest.fixture
def project(tmp_path, capsys) -> Project:
    return Project(tmp_path / "proj", capsys)


HUSKY_RUN = """
ingest:
  source:
    kind: bag
    paths: ["{bag}"]
    topics:
      gnss: /fix
      poses: /husky_velocity_controller/odom
      imu: /imu/data
georef:
  align: se3
  rotation: yaw
  pose_sigma_m: 2.0  # wheel odometry drifts by metres (data/runs/husky_test1.yaml)
"""


def _with_husky_run(root: Path, bag: Path) -> None:
    """Copy the Husky bag into ``root``'s raw data (so tests may corrupt it) and write run ``husky`` reading it."""
    raw = root / "data" / "raw" / "husky"
    raw.mkdir(parents=True)
    shutil.copy(bag, raw / "test1.bag")
    (root / "data" / "runs").mkdir(parents=True, exist_ok=True)
    (root / "data" / "runs" / "husky.yaml").write_text(HUSKY_RUN.format(bag="test1.bag"))


@pytest.fixture
def husky_project(project, husky_bag) -> Project:
    """A project whose run ``husky`` reads the real Husky bag (copied so tests may corrupt it)."""
    _with_husky_run(project.root, husky_bag)
    return project


@pytest.fixture(scope="module")
def husky_run(tmp_path_factory) -> Path:
    """The root of a project where ``orchard run husky`` has completed on the real Husky bag, once per module
    (for tests that only read its artifacts)."""
    from pipeline.cli import main

    root = tmp_path_factory.mktemp("husky-run")
    _with_husky_run(root, shared_file(HUSKY_BAG))
    assert main(["run", "husky", "--root", str(root)]) == 0
    return root


@pytest.fixture(scope="module")
def refine_world():
    """The default refinement world (tests.worlds.refine.perturbed_world): 80 frames, 40 apples, 1 px noise."""
    from tests.worlds.refine import perturbed_world

    return perturbed_world()


@pytest.fixture(scope="module")
def duplicates_world():
    """Second landmarks and touching neighbours for refine's association (tests.worlds.duplicates)."""
    from tests.worlds.duplicates import duplicates_world as build

    return build()


@pytest.fixture(scope="module", params=[(1280, 720), (1000, 563)], ids=["1280x720", "1000x563"])
def onnx_world(request, tmp_path_factory):
    """``(frame, {"v5": path, "v8": path})``: the fake YOLO models of tests.worlds.onnx exported for a frame
    of the parameter's size (the world imports torch, so it is imported here, after the tests' skips)."""
    from tests.worlds.onnx import fake_yolo_models

    return fake_yolo_models(*request.param, tmp_path_factory.mktemp("onnx"))


# property tests draw the same examples on every run, so CI is reproducible
from hypothesis import settings as _hyp_settings  # noqa: E402

_hyp_settings.register_profile("orchard", derandomize=True, deadline=None)
_hyp_settings.load_profile("orchard")


# --- the fault matrix (tests/faults): every test marked ``fault(item=N, case=...)``, printed as case -> outcome

_FAULT_OUTCOMES: dict[str, tuple[int, str, str]] = {}


def _fault_marker(item: pytest.Item):
    return item.get_closest_marker("fault")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    marker = _fault_marker(item)
    if marker is None:
        return
    number = int(marker.kwargs.get("item", 0))
    case = str(marker.kwargs.get("case", item.name))
    previous = _FAULT_OUTCOMES.get(item.nodeid)
    if report.when == "call" or (report.when == "setup" and report.outcome != "passed"):
        _FAULT_OUTCOMES[item.nodeid] = (number, case, "skipped" if report.skipped else report.outcome)
    elif report.when == "teardown" and report.failed and previous is not None:
        _FAULT_OUTCOMES[item.nodeid] = (number, case, "failed")


def pytest_terminal_summary(terminalreporter):
    if not _FAULT_OUTCOMES:
        return
    rows = sorted(_FAULT_OUTCOMES.values(), key=lambda r: (r[0], r[1]))
    terminalreporter.section("fault matrix (issue 17): case -> outcome")
    for number, case, result in rows:
        terminalreporter.write_line(f"item {number:>2}  {case} -> {'held' if result == 'passed' else result.upper()}")
    held = sum(r[2] == "passed" for r in rows)
    terminalreporter.write_line(f"{len(rows)} cases: {held} held, {len(rows) - held} did not")


HEAVY = ("scipy", "pandas", "matplotlib", "torch", "open3d", "cv2", "dask", "distributed", "gtsam", "sklearn",
         "PIL", "rasterio", "pyproj", "pyogrio", "shapely", "onnxruntime", "faiss", "rosbags", "jinja2", "tqdm")
"""libraries that only a stage's computation (or a cluster) needs"""

_PROBE = """
import json, sys
from pipeline.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "modules": sorted({m.split(".")[0] for m in sys.modules})}))
"""


def cli_modules(*args: str, cwd: Path) -> tuple[int, set[str]]:
    """Run ``orchard ARGS`` in a fresh interpreter: its exit status and the top-level modules it imported."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", _PROBE, "-q", *args], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    return doc["rc"], set(doc["modules"])
