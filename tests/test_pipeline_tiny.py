"""End to end on the tiny synthetic twin: every stage through the CLI, caching, and Dask equivalence."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.conftest import HEAVY, ROOT, Project, cli_modules

STAGES = ["simulate", "ingest", "georef", "placerec", "detect", "track", "triangulate", "refine", "semantic",
          "branches", "yieldmap", "export", "report"]
DELIVERABLES = ["yield_map.gpkg", "yield_map.kml", "yield_map.kmz", "yield_map.pdf", "yield_map.png", "mass.tif",
                "landmarks.ply", "summary.csv", "trees.csv", "tracks_mot.txt", "seqinfo.ini", "trajectory_fused.tum",
                "trajectory_refined.tum", "report.html", "semantic_map.ply", "occupancy.tif", "capsules.ply"]

pytestmark = pytest.mark.slow  # the tiny DAG through the CLI and a LocalCluster (a minute and more)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """A project root where `orchard run tiny` has completed once (threads scheduler, the default)."""
    from pipeline.cli import main

    root = tmp_path_factory.mktemp("tiny") / "proj"
    (root / "data" / "runs").mkdir(parents=True)
    shutil.copy(ROOT / "data" / "runs" / "tiny.yaml", root / "data" / "runs" / "tiny.yaml")
    assert main(["-q", "run", "tiny", "--root", str(root)]) == 0
    return root


def test_every_stage_ran_and_deliverables_exist(tiny):
    for s in STAGES:
        assert (tiny / "data" / "artifacts" / "tiny" / s / "manifest.json").is_file(), s
    for f in DELIVERABLES:
        p = tiny / "reports" / "tiny" / f
        assert p.is_file() and p.stat().st_size > 0, f


def test_second_run_does_no_work(tiny, capsys):
    from pipeline.cli import main

    assert main(["run", "tiny", "--root", str(tiny)]) == 0
    out = capsys.readouterr().out
    assert f"0 stage(s) ran, {len(STAGES)} up to date" in out


def test_deleted_deliverable_is_republished_without_recomputing(tiny, capsys):
    from pipeline.cli import main

    kml = tiny / "reports" / "tiny" / "yield_map.kml"
    data = kml.read_bytes()
    kml.unlink()
    assert main(["run", "tiny", "--root", str(tiny)]) == 0
    assert "0 stage(s) ran" in capsys.readouterr().out
    assert kml.read_bytes() == data


def test_local_cluster_gives_byte_identical_parquet(tiny, tmp_path, capsys):
    """The same DAG through a distributed LocalCluster with 2 worker processes writes the same bytes."""
    from distributed import LocalCluster

    from pipeline.cli import main

    other = tmp_path / "proj"
    (other / "data" / "runs").mkdir(parents=True)
    shutil.copy(tiny / "data" / "runs" / "tiny.yaml", other / "data" / "runs" / "tiny.yaml")
    # the generated recording is an input here, not what is compared: reuse it (it is deterministic)
    shutil.copytree(tiny / "data" / "artifacts" / "tiny" / "simulate", other / "data" / "artifacts" / "tiny" / "simulate")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert main(["-q", "run", "tiny", "--root", str(other), "--scheduler", cluster.scheduler_address]) == 0
    _assert_same_parquet(tiny, other)
    p = Project(other, capsys)
    assert p.manifest("tiny", "detect")["scheduler"].startswith("tcp://")


def test_parameter_change_reruns_only_downstream(tiny, tmp_path, capsys):
    from pipeline.cli import main

    proj = Project(tiny, capsys)
    before = {s: proj.manifest("tiny", s)["build"] for s in STAGES}
    cfg = tiny / "data" / "runs" / "tiny.yaml"
    original = cfg.read_text()
    try:
        cfg.write_text(original + "yield:\n  grid:\n    size_m: 2.0\n")
        assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0
        after = {s: proj.manifest("tiny", s)["build"] for s in STAGES}
        changed = {s for s in STAGES if after[s] != before[s]}
        assert changed == {"yieldmap", "export", "report"}
    finally:
        cfg.write_text(original)


def _status(src: Path, root: Path) -> dict[str, str]:
    """``orchard status tiny`` run with the source tree ``src``: stage -> state (with its reason)."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, "-m", "pipeline.cli", "status", "tiny", "--root", str(root)], env=env,
                         capture_output=True, text=True, check=True, cwd=src).stdout
    rows = [line.split(None, 1) for line in out.splitlines()[1:]]
    return {name: rest.split("s  ", 1)[-1].strip() for name, rest in rows}


def test_an_edit_to_a_shared_module_makes_every_dependent_stage_stale(tiny, tmp_path):
    """The code hash follows imports: edit stages/common in a copy of the source, and `orchard status`
    (run with that copy) calls every stage stale; edit one stage's own module and only that stage is."""
    from pipeline.cli import main

    assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0  # up to date with the config (other tests edit it)
    src = tmp_path / "src"
    for p in ("pipeline", "stages", "schemas", "sim"):
        shutil.copytree(ROOT / p, src / p, ignore=shutil.ignore_patterns("__pycache__", "weights"))
    # the committed models stay where the run found them: the tiny run detects with the project's default model,
    # a raw input recorded by its resolved path (a copy elsewhere would be a model that "now points elsewhere")
    for weights in (ROOT / "stages").glob("*/weights"):
        (src / weights.relative_to(ROOT)).symlink_to(weights, target_is_directory=True)
    assert set(_status(src, tiny).values()) == {"up to date"}
    shared = src / "stages" / "common" / "interp.py"
    original = shared.read_text()
    shared.write_text(original + "\n# edited\n")
    assert _status(src, tiny) == {s: "stale (code changed)" for s in STAGES}
    shared.write_text(original)
    own = src / "stages" / "triangulate" / "config.py"
    own.write_text(own.read_text() + "\n# edited\n")
    status = _status(src, tiny)
    # only triangulate's code changed; what was built from it is stale through it, not through its own code
    assert status.pop("triangulate") == "stale (code changed)"
    assert {v for v in status.values()} <= {"up to date", "stale (upstream triangulate is stale)",
                                            "stale (upstream refine is stale)", "stale (upstream yieldmap is stale)",
                                            "stale (upstream semantic is stale)"}
    assert status["detect"] == "up to date" and status["refine"] == "stale (upstream triangulate is stale)"


def test_a_one_stage_rerun_leaves_everything_built_from_it_stale(tiny, capsys):
    """`--only triangulate --force`: refine's input was rebuilt, and yieldmap, export and report were built
    from that refine, so status calls them stale too, and the command says the deliverables are older."""
    from pipeline.cli import main

    proj = Project(tiny, capsys)
    assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0
    rc, out, _ = proj.cli("run", "tiny", "--only", "triangulate", "--force")
    assert rc == 0 and "are from an older build" in out
    rc, out, _ = proj.cli("status", "tiny")
    state = {line.split()[0]: line for line in out.splitlines()[1:]}
    assert "stale (input triangulate.landmarks_init was rebuilt)" in state["refine"]
    assert "stale (upstream refine is stale)" in state["yieldmap"]
    assert "stale (upstream yieldmap is stale)" in state["export"]
    assert "stale" in state["report"] and "up to date" in state["detect"]
    assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0


def test_a_no_op_rerun_imports_no_stage_library(tiny):
    """With every stage up to date, `orchard run` reads manifests and stats files: no SciPy, Dask, matplotlib,
    torch... (they made a no-op rerun take seconds)."""
    from pipeline.cli import main

    assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0  # up to date (other tests edit the config)
    rc, modules = cli_modules("run", "tiny", "--root", str(tiny), cwd=tiny)
    assert rc == 0
    assert modules & set(HEAVY) == set()
    assert {"pydantic", "pipeline", "stages"} <= modules


def _parquet_files(root: Path) -> dict[str, bytes]:
    """Every Parquet table and bag under the tiny run's artifacts (the twin's truth included), by path."""
    base = root / "data" / "artifacts" / "tiny"
    return {str(p.relative_to(base)): p.read_bytes() for p in sorted(base.rglob("*"))
            if p.is_file() and p.suffix in (".parquet", ".bag")}


def test_progress_bars_change_no_artifact_byte(tiny, tmp_path, capsys):
    """The whole DAG with progress bars on (as on a terminal): the same bag and Parquet bytes as without,
    and the bars were drawn: the twin's frames and the partitioned stages' partitions."""
    import os
    import subprocess
    import sys

    from pipeline.cli import main
    from pipeline.config import load_run_config
    from pipeline.graph import DAG
    from pipeline.runner import Runner, RunOptions
    from pipeline.runs import RunPaths

    assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0  # up to date (other tests edit the config)
    other = tmp_path / "proj"
    (other / "data" / "runs").mkdir(parents=True)
    shutil.copy(tiny / "data" / "runs" / "tiny.yaml", other / "data" / "runs" / "tiny.yaml")
    paths = RunPaths(other, "tiny")
    capsys.readouterr()
    Runner(paths, load_run_config(paths), DAG).run(RunOptions(progress=True))
    err = capsys.readouterr().err
    assert "simulate frames" in err and "detect partitions" in err and "semantic partitions" in err
    expected = _parquet_files(tiny)
    assert len(expected) >= 20 and _parquet_files(other) == expected

    # stderr a pipe (a CI log): the CLI draws no bar, and the rerun stage writes the same bytes again
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("CI", None)
    res = subprocess.run([sys.executable, "-m", "pipeline.cli", "run", "tiny", "--root", str(other), "--only",
                          "detect", "--force"], env=env, cwd=other, capture_output=True, text=True, timeout=600,
                         check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "detect       running" in res.stderr  # the log still says what runs
    assert "partitions" not in res.stderr and "\r" not in res.stderr
    assert _parquet_files(other) == expected


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_command() -> list[str]:
    """The ``dask`` console script beside this interpreter (what a user types), else ``python -m dask``."""
    import sys

    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "dask"]


def test_a_separately_started_cluster_gives_byte_identical_parquet(tiny, tmp_path, capsys):
    """`dask scheduler` and two `dask worker` processes started as a user with a cluster would (README, "Run on
    a cluster"), the tiny DAG sent to them with --scheduler tcp://...: the same Parquet bytes as the threaded
    default. The processes are stopped whatever happens."""
    import os
    import signal
    import subprocess

    from distributed import Client

    from pipeline.cli import main

    assert main(["-q", "run", "tiny", "--root", str(tiny)]) == 0  # up to date (other tests edit the config)
    other = tmp_path / "proj"
    (other / "data" / "runs").mkdir(parents=True)
    shutil.copy(tiny / "data" / "runs" / "tiny.yaml", other / "data" / "runs" / "tiny.yaml")
    # the generated recording is an input here, not what is compared: reuse it (it is deterministic)
    shutil.copytree(tiny / "data" / "artifacts" / "tiny" / "simulate", other / "data" / "artifacts" / "tiny" / "simulate")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    # the workers import the stage functions from this checkout, as a worker with the project installed would
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    dask = _dask_command()
    logs = tmp_path / "cluster"
    logs.mkdir()
    procs: list[subprocess.Popen] = []

    def start(name: str, *args: str) -> None:
        with open(logs / f"{name}.log", "w") as out:  # the child keeps its own copy of the descriptor
            procs.append(subprocess.Popen([*dask, *args], env=env, cwd=tmp_path, stdout=out,
                                          stderr=subprocess.STDOUT, start_new_session=True))

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
        for w in (1, 2):
            start(f"worker{w}", "worker", address, "--nthreads", "1", "--no-dashboard", "--name", f"w{w}")
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            assert len(client.scheduler_info()["workers"]) == 2
        assert main(["-q", "run", "tiny", "--root", str(other), "--scheduler", address]) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=30)
    _assert_same_parquet(tiny, other)
    assert Project(other, capsys).manifest("tiny", "detect")["scheduler"] == address
    assert all(p.poll() is not None for p in procs)


def _assert_same_parquet(tiny, other) -> None:
    """Every stage's Parquet of the tiny run in ``other`` is byte-identical to that in ``tiny`` (at least 15).

    A failure names every file that differs and, in each, the columns whose values differ, so that a rare
    thread- or process-dependent result says where it comes from the first time it shows."""
    compared, differ = 0, []
    for s in STAGES[1:]:
        a = tiny / "data" / "artifacts" / "tiny" / s
        b = other / "data" / "artifacts" / "tiny" / s
        for f in sorted(a.glob("*.parquet")):
            if f.read_bytes() != (b / f.name).read_bytes():
                differ.append(f"{s}/{f.name} ({_differing_columns(f, b / f.name)})")
            compared += 1
    assert not differ, "differ: " + "; ".join(differ)
    assert compared >= 15


def _differing_columns(a: Path, b: Path) -> str:
    """The columns of two Parquet files whose values differ (NaN equal to NaN), with the count of rows."""
    import numpy as np
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.schema != tb.schema or ta.num_rows != tb.num_rows:
        return f"schema or rows differ: {ta.num_rows} vs {tb.num_rows} rows"
    cols = []
    for name in ta.column_names:
        x, y = ta[name].to_numpy(zero_copy_only=False), tb[name].to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            differs = ~((x == y) | (np.isnan(x) & np.isnan(y)))
        else:
            differs = np.array([repr(u) != repr(v) for u, v in zip(x, y, strict=True)], bool)
        if differs.any():
            cols.append(f"{name}: {int(differs.sum())} rows")
    return ", ".join(cols) or "same values, other bytes"
