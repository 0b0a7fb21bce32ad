"""End to end: every stage of a run, each in its own process, with wall time, CPU time, peak RSS and items/s.

One run of the pipeline through the CLI (``orchard run RUN --only STAGE --force``), stage by stage in
dependency order, in a bench project folder of its own (``--root``; the repository's artifacts are never
touched unless ``--root`` names the repository). Per stage it records the engine's wall time (from the
stage's manifest: load, compute, write; the interpreter's start is not in it), the CPU time and peak RSS of
the stage's process and of every process it waited for (``os.wait4``: the twin's rendering workers are in
it), and items per second in the unit that fits the stage (frames, landmarks, map points, apples).
The partitioned stages (detect, track, triangulate, semantic) run once per ``--workers`` count: the baseline
of the same work in the same bench is the first count (1 worker). ``--root .`` benches the repository's
own run (its artifacts are rebuilt, and up to date at the end).

The run is the demo (``--run demo``, its config as committed) or a synthetic preset with the demo's
settings (``--preset paper-lite``: the paper's block at the demo's resolution and frame rate), recorded
whole or in part (``--fraction 0.5``: half the traversal; ``--max-duration-s 60``: the first minute).
``--compare A.json B.json ...`` prints the cost-against-run-length table of earlier benches (ms per frame
of each stage: constant when a stage's cost grows linearly with the run's length).

    python -m bench.e2e --run tiny
    python -m bench.e2e --run demo --workers 1 2
    python -m bench.e2e --preset paper-lite --max-duration-s 60
    python -m bench.e2e --preset paper-lite --fraction 1      (the full block: ~11,000 frames)
    python -m bench.e2e --compare bench/e2e_tables/demo.json bench/e2e_tables/paper-lite-100pct.json
    python -m bench.e2e --preset paper-lite --fraction 1 --stages simulate      (the twin now ...)
    python -m bench.e2e --preset paper-lite --fraction 1 --reuse simulate       (... the pipeline later)

Every measured stage's cost is also kept in the bench folder (``bench-costs/STAGE-WORKERS.json``):
``--reuse STAGE`` takes that earlier measurement instead of running the stage again (its outputs are still
in the folder), and the table marks it as reused, with the time it was measured.

Tables go to ``--out`` (default ``reports/bench/e2e/<label>.md`` and ``.json``). The machine may be shared:
the load average at the start and the end is in the table; CPU times are less noisy than wall times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]

ITEMS = {
    # stage -> (unit, stage whose output counts the items, output) -- items/s = items / the stage's wall time
    "simulate": ("frames", "ingest", "frame_index"),
    "ingest": ("frames", "ingest", "frame_index"),
    "georef": ("frames", "georef", "frame_poses"),
    "placerec": ("keyframes", "placerec", "descriptors"),
    "detect": ("frames", "ingest", "frame_index"),
    "track": ("frames", "ingest", "frame_index"),
    "triangulate": ("observations", "triangulate", "observations_init"),
    "refine": ("landmarks", "refine", "landmarks_refined"),
    "semantic": ("map points", "semantic", "semantic_points"),
    "branches": ("map points", "semantic", "semantic_points"),
    "yieldmap": ("apples", "yieldmap", "apples"),
    "export": ("apples", "yieldmap", "apples"),
    "report": ("apples", "yieldmap", "apples"),
}
"""what a stage's throughput is counted in"""


@dataclass
class StageCost:
    """One stage's run: its cost and its throughput."""

    stage: str
    workers: int
    wall_s: float
    """the engine's wall time of the stage (manifest ``wall_s``) [s]"""
    process_wall_s: float
    """the stage's process from start to exit, interpreter start-up included [s]"""
    cpu_s: float
    """user + system CPU time of the process and the processes it waited for, the interpreter's start and the
    CLI's imports (about 1 s) included [s]"""
    peak_rss_mb: float
    """largest resident set of the process or of one it waited for [MiB]"""
    items: int = 0
    unit: str = ""
    rows: dict[str, int] = field(default_factory=dict)
    measured_at: str = ""
    """UTC time the stage finished [ISO 8601]"""
    reused: bool = False
    """the cost of an earlier measurement in the bench folder (``--reuse``), not of this bench's run"""

    @property
    def items_per_s(self) -> float:
        return self.items / self.wall_s if self.wall_s > 0 else 0.0


def run_config(args) -> tuple[str, dict]:
    """The bench run's label and config: a committed run's, or the demo's with another sim preset and length."""
    from pipeline.config import run_config_data
    from pipeline.runs import expand_project

    # the committed config with the runs it extends merged in, and its project paths pointing at this checkout
    # (the bench folder holds the config alone: no base config beside it, no weights under it)
    merged = run_config_data(ROOT / "data" / "runs" / f"{args.run}.yaml", f"data/runs/{args.run}.yaml")
    base = _expanded(merged, lambda v: expand_project(v, ROOT))
    label = args.run
    if args.preset:
        base["simulate"] = {**base.get("simulate", {}), "preset": args.preset}
        base["description"] = f"bench.e2e: sim preset {args.preset} with the settings of run {args.run}"
        label = args.preset
    duration = args.max_duration_s
    if args.fraction is not None:
        duration = None
        if args.fraction < 1:
            full = traversal_s(base["simulate"].get("preset", "demo"), int(base["simulate"].get("seed", 0)))
            duration = args.fraction * full
        label += f"-{round(100 * args.fraction)}pct"
    elif duration is not None:
        label += f"-{duration:g}s"
    if duration is not None:
        base["simulate"] = {**base.get("simulate", {}), "max_duration_s": round(duration, 3)}
    return (args.label or label), base


def _child_env() -> dict[str, str]:
    """The environment of a child process: this one's, with the checkout first on ``PYTHONPATH``."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def _expanded(value, fn):
    """``value`` (a config's mappings, lists and scalars) with ``fn`` applied to every string in it."""
    if isinstance(value, dict):
        return {k: _expanded(v, fn) for k, v in value.items()}
    if isinstance(value, list):
        return [_expanded(v, fn) for v in value]
    return fn(value) if isinstance(value, str) else value


def traversal_s(preset_name: str, seed: int) -> float:
    """The length of a preset's whole drive [s] (the trajectory alone, nothing rendered), computed in a child
    process: on Linux a child's peak RSS (``ru_maxrss``) starts at its parent's at the fork, so a bench process
    that had built the paper block's world would lend its ~1.4 GB to every stage it measures."""
    code = ("import sys; from sim import preset; from sim.world import build_world; "
            "print(build_world(preset(sys.argv[1]), int(sys.argv[2])).traj.duration_s)")
    env = _child_env()
    out = subprocess.run([sys.executable, "-c", code, preset_name, str(seed)], cwd=ROOT, check=True,
                         capture_output=True, text=True, env=env)
    return float(out.stdout.strip().splitlines()[-1])


def stage_order(root: Path, run: str) -> tuple[list[str], set[str]]:
    """The run's stages in dependency order, and which of them take a partition map."""
    from pipeline.config import load_run_config
    from pipeline.graph import DAG
    from pipeline.runs import RunPaths

    cfg = load_run_config(RunPaths(root, run))
    order = DAG.order(cfg)
    return order, {n for n in order if DAG[n].parallel}


def run_stage(root: Path, run: str, stage: str, workers: int, log) -> StageCost:
    """``orchard run RUN --only STAGE --force --workers N`` in its own process, measured."""
    cmd = [sys.executable, "-m", "pipeline.cli", "-q", "run", run, "--root", str(root), "--only", stage, "--force",
           "--workers", str(workers), "--no-progress"]
    env = _child_env()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"bench.e2e: stage {stage} failed (exit {proc.returncode}); see {log.name}")
    man = json.loads((root / "data" / "artifacts" / run / stage / "manifest.json").read_text())
    rows = {k: v["rows"] for k, v in man["outputs"].items() if "rows" in v}
    cost = StageCost(stage=stage, workers=workers, wall_s=float(man["wall_s"]), process_wall_s=wall,
                     cpu_s=usage.ru_utime + usage.ru_stime, peak_rss_mb=usage.ru_maxrss / 1024.0, rows=rows,
                     measured_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    kept = cost_path(root, stage, workers)
    kept.parent.mkdir(parents=True, exist_ok=True)
    kept.write_text(json.dumps(asdict(cost), indent=2) + "\n")
    return cost


def cost_path(root: Path, stage: str, workers: int) -> Path:
    """Where the bench folder keeps a stage's measured cost."""
    return root / "bench-costs" / f"{stage}-{workers}.json"


def reused_cost(root: Path, run: str, stage: str, workers: int) -> StageCost:
    """A stage's cost measured by an earlier bench in this folder, whose outputs are still there."""
    kept = cost_path(root, stage, workers)
    if not kept.is_file() or not (root / "data" / "artifacts" / run / stage / "manifest.json").is_file():
        raise SystemExit(f"bench.e2e: --reuse {stage}: no earlier measurement of it in {root} ({kept} or its "
                         "outputs missing); run the bench once without --reuse")
    doc = json.loads(kept.read_text())
    return StageCost(**{**doc, "reused": True})


def count_items(root: Path, run: str, costs: list[StageCost]) -> None:
    """Fill in each stage's items from the manifests of the run (after every stage ran)."""
    mans: dict[str, dict] = {}
    for c in costs:
        unit, stage, output = ITEMS.get(c.stage, ("", "", ""))
        if not stage:
            continue
        if stage not in mans:
            p = root / "data" / "artifacts" / run / stage / "manifest.json"
            mans[stage] = json.loads(p.read_text()) if p.is_file() else {}
        c.items = int(mans[stage].get("outputs", {}).get(output, {}).get("rows", 0))
        c.unit = unit


def machine() -> dict:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu_model": model, "cpus": os.cpu_count(), "load_avg_1_5_15": [round(x, 2) for x in os.getloadavg()]}


def markdown(doc: dict) -> str:
    """The bench's tables: every stage at the first worker count; then the partitioned stages per count."""
    first = doc["workers"][0]
    rows = [c for c in doc["stages"] if c["workers"] == first]
    start, end = doc["machine_start"], doc["machine_end"]
    about = (f"{doc['frames']} frames, {doc['apples']} apples; sim `{json.dumps(doc['config']['simulate'])}`; "
             f"CPU {start['cpu_model']} ({start['cpus']} cores, shared); load average {start['load_avg_1_5_15']} "
             f"at the start, {end['load_avg_1_5_15']} at the end; {first} worker(s).")
    out = [f"# bench.e2e: {doc['label']}", "", about, "",
           "| stage | wall [s] | CPU [s] | CPU/wall | peak RSS [MiB] | items | items/s |",
           "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for c in rows:
        rate = c["items"] / c["wall_s"] if c["wall_s"] > 0 else 0.0
        name = c["stage"] + (f" (reused: measured {c['measured_at']})" if c.get("reused") else "")
        out.append(f"| {name} | {c['wall_s']:.2f} | {c['cpu_s']:.2f} | {c['cpu_s'] / max(c['wall_s'], 1e-9):.2f} "
                   f"| {c['peak_rss_mb']:.0f} | {c['items']} {c['unit']} | {rate:.1f} |")
    sim = [c for c in rows if c["stage"] == "simulate"]
    rest = [c for c in rows if c["stage"] != "simulate"]
    total = (f"all stages but simulate: wall {sum(c['wall_s'] for c in rest):.1f} s, CPU "
             f"{sum(c['cpu_s'] for c in rest):.1f} s, peak RSS "
             f"{max((c['peak_rss_mb'] for c in rest), default=0):.0f} MiB")
    if sim:
        total += f"; simulate: wall {sim[0]['wall_s']:.1f} s, CPU {sim[0]['cpu_s']:.1f} s"
    out += ["", total]
    # the partitioned stages this bench measured (a --stages subset may have none)
    part = [s for s in doc["partitioned"] if any(c["stage"] == s for c in doc["stages"])]
    if len(doc["workers"]) > 1 and part:
        title = f"partitioned stages by worker count (wall [s]; speed-up against {first} worker(s), same bench):"
        out += ["", title, "",
                "| stage | " + " | ".join(f"{k} worker(s)" for k in doc["workers"]) + " | speed-up |",
                "| --- | " + " | ".join("---:" for _ in doc["workers"]) + " | ---: |"]
        total = {k: 0.0 for k in doc["workers"]}
        for s in part:
            walls = {c["workers"]: c["wall_s"] for c in doc["stages"] if c["stage"] == s}
            for k in doc["workers"]:
                total[k] += walls.get(k, 0.0)
            last = doc["workers"][-1]
            out.append(f"| {s} | " + " | ".join(f"{walls.get(k, 0.0):.2f}" for k in doc["workers"]) +
                       f" | {walls[first] / max(walls.get(last, 0.0), 1e-9):.2f}x |")
        last = doc["workers"][-1]
        out.append("| **together** | " + " | ".join(f"{total[k]:.2f}" for k in doc["workers"]) +
                   f" | {total[first] / max(total[last], 1e-9):.2f}x |")
    return "\n".join(out) + "\n"


def compare(paths: list[Path]) -> str:
    """Cost against run length: each stage's wall ms per frame in each bench (constant: linear)."""
    docs = [json.loads(p.read_text()) for p in paths]
    stages: list[str] = []
    for d in docs:
        for c in d["stages"]:
            if c["stage"] not in stages:
                stages.append(c["stage"])
    head = "| stage | " + " | ".join(f"{d['label']} ({d['frames']} frames)" for d in docs) + " |"
    out = [("cost against run length: each stage's wall time [s] and CPU ms per frame (first worker count of each "
           "bench; CPU includes each stage process's ~1 s start, which weighs on short runs)"),
           "", head, "| --- | " + " | ".join("---:" for _ in docs) + " |"]
    for s in stages:
        cells = []
        for d in docs:
            c = next((c for c in d["stages"] if c["stage"] == s and c["workers"] == d["workers"][0]), None)
            cells.append("" if c is None else f"{c['wall_s']:.1f} s, {1e3 * c['cpu_s'] / max(d['frames'], 1):.1f} ms/f")
        out.append(f"| {s} | " + " | ".join(cells) + " |")
    rest = []
    for d in docs:
        cs = [c for c in d["stages"] if c["workers"] == d["workers"][0] and c["stage"] != "simulate"]
        rest.append(f"{sum(c['wall_s'] for c in cs):.0f} s, {1e3 * sum(c['cpu_s'] for c in cs) / max(d['frames'], 1):.0f}"
                    f" ms/f, {max((c['peak_rss_mb'] for c in cs), default=0):.0f} MiB")
    out.append("| all but simulate (peak RSS) | " + " | ".join(rest) + " |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", default="demo", help="committed run whose config is used (default demo)")
    ap.add_argument("--preset", help="sim preset replacing the run's (e.g. paper-lite)")
    length = ap.add_mutually_exclusive_group()
    length.add_argument("--fraction", type=float, help="record this fraction of the preset's whole traversal")
    length.add_argument("--max-duration-s", type=float, help="record only the first S seconds")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                    help="worker counts: the first runs every stage, the others rerun the partitioned ones")
    ap.add_argument("--root", type=Path, help="bench project folder (default /tmp/bench-e2e/<label>)")
    ap.add_argument("--label", help="name of the bench's tables (default from run, preset and length)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench" / "e2e", help="folder of the tables")
    ap.add_argument("--compare", type=Path, nargs="+", metavar="JSON", help="print the length table of benches")
    ap.add_argument("--stages", nargs="+", metavar="STAGE", help="run only these stages (default: every stage)")
    ap.add_argument("--reuse", nargs="+", default=[], metavar="STAGE",
                    help="take these stages' costs from an earlier bench in the same folder instead of rerunning them")
    args = ap.parse_args(argv)
    if args.compare:
        sys.stdout.write(compare(args.compare))
        return 0

    label, cfg = run_config(args)
    root = (args.root or Path("/tmp/bench-e2e") / label).resolve()
    if root == ROOT and (args.preset or args.fraction is not None or args.max_duration_s is not None):
        raise SystemExit("bench.e2e: --root names the repository: only a committed run as it is (no --preset, "
                         "--fraction or --max-duration-s)")
    run = args.run if root == ROOT else label
    if root != ROOT:
        (root / "data" / "runs").mkdir(parents=True, exist_ok=True)
        (root / "data" / "runs" / f"{run}.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
        # a field run's raw inputs stay where its config points (relative paths: the repository's data/raw)
        if (ROOT / "data" / "raw" / args.run).exists() and not (root / "data" / "raw" / run).exists():
            (root / "data" / "raw").mkdir(parents=True, exist_ok=True)
            os.symlink(ROOT / "data" / "raw" / args.run, root / "data" / "raw" / run)
    args.out.mkdir(parents=True, exist_ok=True)
    order, partitioned = stage_order(root, run)
    unknown = sorted(set(args.stages or []).union(args.reuse) - set(order))
    if unknown:
        raise SystemExit(f"bench.e2e: --stages/--reuse: {', '.join(unknown)} not a stage of run {run} "
                         f"({', '.join(order)})")
    doc = {"label": label, "run": run, "root": str(root), "config": cfg, "workers": args.workers,
           "partitioned": [s for s in order if s in partitioned], "machine_start": machine(), "stages": []}
    costs: list[StageCost] = []
    with open(args.out / f"{label}.log", "w") as log:
        # a partitioned stage runs with every worker count before the next stage runs (its outputs are the same
        # bytes each time), so the run ends with every stage up to date
        for s in order:
            if args.stages and s not in args.stages:
                continue
            for k in args.workers if s in partitioned else args.workers[:1]:
                c = reused_cost(root, run, s, k) if s in args.reuse else run_stage(root, run, s, k, log)
                costs.append(c)
                print(f"{s:<12} {k} worker(s) {c.wall_s:8.2f} s wall {c.cpu_s:8.2f} s CPU {c.peak_rss_mb:7.0f} MiB",
                      flush=True)
    count_items(root, run, costs)
    doc["stages"] = [{**asdict(c), "items_per_s": c.items_per_s} for c in costs]
    doc["machine_end"] = machine()
    doc["frames"] = next((c.items for c in costs if c.stage == "ingest"), 0)
    doc["apples"] = next((c.items for c in costs if c.stage == "yieldmap"), 0)
    (args.out / f"{label}.json").write_text(json.dumps(doc, indent=2) + "\n")
    table = markdown(doc)
    (args.out / f"{label}.md").write_text(table)
    sys.stdout.write("\n" + table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
