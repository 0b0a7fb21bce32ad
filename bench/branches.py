"""Benchmark of the branches stage: ms per 65,536-point frame on 1 and 2 workers, beside Open3D's covariance
estimate on the same points; and (``--run``) the stage on a run's artifacts scored against its twin's truth.

    python -m bench.branches                       # speed on a synthetic 65,536-point frame
    python -m bench.branches --run calib           # + the stage on calib's artifacts with the run file's
                                                   #   branches settings, scored against truth
    python -m bench.branches --run calib --set capsules.min_linearity=0.7   # a config change (tuning on calib)
    python -m bench.branches --run calib --true-poses   # + on a map built with the twin's true poses
    python -m bench.branches --no-speed --ouster /tmp/branches_ouster.png   # the real Ouster row scan
    python -m bench.branches --no-speed --run calib --twins 2000-2005 --labeller geometric mixer \
        --set use_wood_labels=true           # geometric baseline vs the learned mixer, same maps (bench/branches_mixer.md)

The paper reports 28.4 ms per 65,536-point frame on a Jetson Orin NX GPU (tokenisation 6.1 ms of it); this is
the geometric baseline on the CPU (the learned mixer: ``--labeller mixer``).

``--twins A-B``: held-out twin orchards (pipeline.branch_twins: the tiny row with the demo's LiDAR, its map
built with the true poses and labelled as a twin run's semantic map), each labeller on the same maps, scored
against the twins' cylinders and pooled (recall over all observed cylinders, precision over all capsules,
radius and clearance errors over all matched capsules and pairs, Chamfer the mean of the twins').
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas.ground_truth import read_scene, read_truth
from schemas.reports.georef import GeorefReport
from schemas.semantic import SEMANTIC_POINTS
from schemas.table import TableRef
from stages.branches import clearance as cl
from stages.branches import evaluate as ev
from stages.branches import stage as st
from stages.branches import tokens as tk
from stages.branches.capsules import fit_capsules
from stages.branches.config import BranchesConfig
from stages.branches.morton import morton_order
from stages.common.frames import parse_origin
from stages.common.poses import Poses

FRAME_POINTS = 65_536


def synthetic_frame(n: int = FRAME_POINTS, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A frame of ``n`` points 1-3 m beside a straight 4 m drive along x: 60 % on 40 random branch cylinders
    (radius 5-40 mm), 40 % on leaf-sized planar patches, 1 cm noise; and the drive's poses ``(20, 3)``."""
    rng = np.random.default_rng(seed)
    nb = int(0.6 * n)
    a = np.c_[rng.uniform(0, 4, 40), rng.uniform(1.0, 2.5, 40), rng.uniform(-1.0, 1.0, 40)]
    u = rng.normal(size=(40, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rad = rng.uniform(0.005, 0.04, 40)
    k = rng.integers(0, 40, nb)
    ref = np.cross(u[k], np.where(np.abs(u[k, 2:3]) < 0.9, [0, 0, 1.0], [1.0, 0, 0]))
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    other = np.cross(u[k], ref)
    phi = rng.uniform(0, 2 * np.pi, nb)
    branch = a[k] + rng.uniform(0, 0.5, nb)[:, None] * u[k] + rad[k, None] * (np.cos(phi)[:, None] * ref
                                                                                + np.sin(phi)[:, None] * other)
    nl = n - nb
    c = np.c_[rng.uniform(0, 4, 400), rng.uniform(1.0, 2.5, 400), rng.uniform(-1.0, 1.0, 400)]
    j = rng.integers(0, 400, nl)
    leaf = c[j] + np.c_[rng.uniform(-0.04, 0.04, (nl, 2)), np.zeros(nl)]
    xyz = np.vstack([branch, leaf]) + rng.normal(0, 0.01, (n, 3))
    drive = np.c_[np.linspace(0, 4, 20), np.zeros(20), np.full(20, 0.5)]
    return xyz, drive


def frame_ms(xyz: np.ndarray, drive: np.ndarray, cfg: BranchesConfig, workers: int, repeat: int = 3) -> dict:
    """Median wall time [ms] of the stage's steps on one frame: tokens, Morton order, capsules, clearance."""
    rng = cKDTree_query(drive, xyz, workers)
    sw = cl.sweep(drive, np.arange(len(drive), dtype=np.int64), cfg.vehicle)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        tok = tk.tokens(xyz, rng, cfg.tokens, workers=workers)
        tok = tok.take(morton_order(tok.xyz, tok.range_m, cfg.morton_bits))
        t1 = time.perf_counter()
        caps = fit_capsules(tok, xyz, cfg.capsules, cfg.tokens)
        cl.clearance(caps.start, caps.end, caps.radius, sw, cfg.vehicle)
        t2 = time.perf_counter()
        times.append((1000 * (t1 - t0), 1000 * (t2 - t1), 1000 * (t2 - t0)))
    tok_ms, caps_ms, total = np.median(np.array(times), axis=0)
    return {"workers": workers, "tokens_ms": round(float(tok_ms), 1), "capsules_clearance_ms": round(float(caps_ms), 1),
            "total_ms": round(float(total), 1), "tokens": len(tok.xyz), "capsules": len(caps.radius)}


def cKDTree_query(drive: np.ndarray, xyz: np.ndarray, workers: int) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(drive).query(xyz, workers=workers)[0]


def open3d_ms(xyz: np.ndarray, k: int, repeat: int = 3) -> float:
    """Median wall time [ms] of Open3D's KNN covariance estimate (the baseline of the token step) on ``xyz``."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        pc.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(k))
        times.append(1000 * (time.perf_counter() - t0))
    return round(float(np.median(times)), 1)


def bench_speed(cfg: BranchesConfig) -> dict:
    xyz, drive = synthetic_frame()
    return {"points": len(xyz), "stage": [frame_ms(xyz, drive, cfg, w) for w in (1, 2)],
            "open3d_covariances_knn32_ms": open3d_ms(xyz, cfg.tokens.neighbours)}


def with_overrides(cfg: BranchesConfig, sets: list[str]) -> BranchesConfig:
    """``cfg`` with dotted ``key=value`` overrides (values parsed as JSON, else kept as text)."""
    doc = cfg.model_dump()
    for item in sets:
        key, _, value = item.partition("=")
        *path, last = key.split(".")
        node = doc
        for p in path:
            node = node[p]
        try:
            node[last] = json.loads(value)
        except json.JSONDecodeError:
            node[last] = value
    return BranchesConfig.model_validate(doc)


def _run_and_score(ref: TableRef, poses_t: pa.Table, truth: Path, origin, cfg: BranchesConfig
                   ) -> tuple[dict, float, dict]:
    """The stage on a map and poses: its outputs, its wall time [s] and its scores against ``truth``."""
    t0 = time.perf_counter()
    out = st.branches(ref, poses_t, config=cfg)
    wall = time.perf_counter() - t0
    poses = Poses.from_table(poses_t)
    order = np.argsort(poses.stamp_ns, kind="stable")
    sw = cl.sweep(poses.centre[order], poses.stamp_ns[order], cfg.vehicle)
    points = ref.read(columns=["x_m", "y_m", "z_m", "scan_id", "point_index"])
    return out, wall, ev.score(out["branch_capsules"], points, truth, origin, sw, cfg.vehicle)


def _summary(out: dict) -> dict:
    return {k: out["branches_report"][k] for k in ("tokens", "capsules", "hazards")}


def bench_run(run: str, cfg: BranchesConfig) -> dict:
    """The stage on ``data/artifacts/<run>``'s semantic map and refined poses (wall time) and its scores."""
    art = Path("data/artifacts") / run
    ref = TableRef(str(art / "semantic" / "semantic_points.parquet"), SEMANTIC_POINTS)
    poses_t = pq.read_table(art / "refine" / "poses_refined.parquet")
    origin = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text()).origin.as_tuple()
    out, wall, scores = _run_and_score(ref, poses_t, art / "simulate" / "work" / "truth", origin, cfg)
    return {"run": run, "wall_s": round(wall, 1), "report": _summary(out), "scores": scores}


def true_pose_map(run: str, out: Path, labels: bool = False) -> tuple[TableRef, pa.Table]:
    """The semantic stage's map build (:func:`stages.semantic.stage.load_map`: voxel grid, cloth-filter ground,
    outlier removal) from the run's scans and the twin's TRUE camera poses, in the truth's own ENU frame, as a
    SEMANTIC_POINTS table at ``out`` (ground class 0, the rest unlabelled; with ``labels`` the rest labelled as
    the small twins of pipeline.branch_twins are: true classes confused like a colour segmenter's, then the
    twin runs' reflectance bands); and the true poses. Scoring the
    capsules of this map against the cylinders measures the perception alone, without the refined poses' drift."""
    from schemas.sensors import LIDAR
    from stages.semantic.config import SemanticConfig
    from stages.semantic.stage import load_map

    art = Path("data/artifacts") / run
    t_cl = np.array(json.loads((art / "semantic" / "semantic_report.json").read_text())["fusion"]["T_camera_lidar"])
    truth_poses = read_truth(art / "simulate" / "work" / "truth", "camera_poses")
    m, is_ground, _, _, _, inten = load_map(TableRef(str(art / "ingest" / "lidar.parquet"), LIDAR),
                                            Poses.from_table(truth_poses), t_cl, SemanticConfig())
    n = len(m.xyz)
    cls = np.where(is_ground, 0, -1).astype(np.int8)
    if labels:
        cls = _twin_labels(m, is_ground, inten, art / "simulate" / "work" / "truth")
    zi, zf = np.zeros(n, np.int32), np.zeros(n, np.float32)
    cols = {"x_m": m.xyz[:, 0], "y_m": m.xyz[:, 1], "z_m": m.xyz[:, 2], "class_id": cls, "logodds_wood": zf,
            "logodds_leaf": zf, "logodds_fruit": zf, "n_observations": zi, "n_raw": m.n_raw.astype(np.int32),
            "scan_id": m.scan_id.astype(np.int32), "point_index": m.point_index.astype(np.int32)}
    cols.update({c: cls for c in SEMANTIC_POINTS.names if c.startswith("class_") and c != "class_id"})
    pq.write_table(SEMANTIC_POINTS.table(cols), out)
    return TableRef(str(out), SEMANTIC_POINTS), truth_poses


def _twin_labels(m, is_ground: np.ndarray, inten: np.ndarray, truth: Path) -> np.ndarray:
    """Labels of a true-pose map as pipeline.branch_twins gives its twins (evaluation only: reads the truth)."""
    from pipeline.branch_twins import REFLECTANCE, camera_labels
    from stages.common.labels_eval import point_truth
    from stages.common.occupancy import GroundHeight
    from stages.semantic.config import ReflectanceConfig
    from stages.semantic.reflectance import apply_bands

    ids = pa.table({"scan_id": m.scan_id.astype(np.int32), "point_index": m.point_index.astype(np.int32)})
    lab = camera_labels(point_truth(ids, truth)[0].astype(np.int8), is_ground, np.random.default_rng(1))
    height = GroundHeight.from_ground(m.xyz[is_ground], 0.5, m.xyz[:, :2]).above(m.xyz)
    return apply_bands(lab, inten, height, ReflectanceConfig(**REFLECTANCE))


def bench_true_poses(run: str, cfg: BranchesConfig, labels: bool = False) -> dict:
    """The stage on the map built with the twin's true poses, scored in the truth's frame."""
    import tempfile

    art = Path("data/artifacts") / run
    truth = art / "simulate" / "work" / "truth"
    with tempfile.TemporaryDirectory() as tmp:
        ref, poses_t = true_pose_map(run, Path(tmp) / "points.parquet", labels)
        origin = parse_origin(read_scene(truth)["origin"], "scene.json")
        out, wall, scores = _run_and_score(ref, poses_t, truth, origin, cfg)
    return {"run": run, "poses": "true", "labels": "twin bands" if labels else "ground only", "wall_s": round(wall, 1),
            "report": _summary(out), "scores": scores}


OUSTER_PCD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "orchard_lidar_ouster" / "orchard.pcd"
DRIVE_OFFSET_M = -1.75
"""the made-up drive beside the Ouster scan's row: half a 3.5 m row spacing to its right [m]"""


def ouster_run(pcd: Path, workdir: Path, cfg: BranchesConfig | None = None) -> tuple[dict, np.ndarray, np.ndarray]:
    """The stage on the real Ouster OS1-128 row scan (one scan, no poses): the semantic stage's map build
    (2 cm voxels, outlier removal) and cloth-filter ground, and a made-up drive: 12 m along the row (the scan's
    x axis) ``DRIVE_OFFSET_M`` to its right, at the sensor's height above the ground (the scan has no poses). Returns the
    stage's outputs, the map points and their ground mask."""
    from stages.common import ground as gr
    from stages.common import lidarmap as lm
    from stages.semantic.config import SemanticConfig

    sem = SemanticConfig()
    m = lm.build_map(lm.single_scan(lm.load_pcd(pcd)), sem.map.voxel_m, sem.map.sor_neighbours,
                     sem.map.sor_std_ratio)
    ground = gr.csf_ground(m.xyz, sem.ground)
    height = float(-np.median(m.xyz[ground, 2]))
    n = len(m.xyz)
    cls = np.where(ground, 0, -1).astype(np.int8)
    zi, zf = np.zeros(n, np.int32), np.zeros(n, np.float32)
    cols = {"x_m": m.xyz[:, 0], "y_m": m.xyz[:, 1], "z_m": m.xyz[:, 2], "class_id": cls, "logodds_wood": zf,
            "logodds_leaf": zf, "logodds_fruit": zf, "n_observations": zi, "n_raw": m.n_raw.astype(np.int32),
            "scan_id": zi, "point_index": m.point_index.astype(np.int32)}
    cols.update({c: cls for c in SEMANTIC_POINTS.names if c.startswith("class_") and c != "class_id"})
    path = Path(workdir) / "ouster_points.parquet"
    pq.write_table(SEMANTIC_POINTS.table(cols), path)
    x = np.arange(0.0, 12.01, 0.1)
    k = len(x)
    poses = pa.table({"frame_id": np.arange(k, dtype=np.int64), "stamp_ns": np.arange(k, dtype=np.int64) * 10 ** 8,
                      "x_m": x, "y_m": np.full(k, DRIVE_OFFSET_M), "z_m": np.zeros(k), "qx": np.zeros(k), "qy": np.zeros(k),
                      "qz": np.zeros(k), "qw": np.ones(k)})
    base = cfg or BranchesConfig()
    cfg = base.model_copy(update={"vehicle": base.vehicle.model_copy(update={"camera_in_vehicle_m": (0.0, 0.0,
                                                                                                     height)})})
    out = st.branches(TableRef(str(path), SEMANTIC_POINTS), poses, config=cfg)
    return out, m.xyz, ground


def capsule_figure(out: dict, xyz: np.ndarray, ground: np.ndarray, png: Path) -> Path:
    """Top and side views of the map (grey) and its capsules (coloured by clearance; hazards in red)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    t = out["branch_capsules"]
    s, e, r, d = ev.capsule_arrays(t)
    fig, axes = plt.subplots(2, 1, figsize=(12, 8))
    cmap = plt.get_cmap("viridis")
    for ax, (i, j, name) in zip(axes, ((0, 1, "top view: y [m]"), (0, 2, "side view: z [m]")), strict=True):
        p = xyz[~ground][::3]
        ax.scatter(p[:, i], p[:, j], s=0.2, c="0.75", rasterized=True)
        for a, b, rad, dd in zip(s, e, r, d, strict=True):
            colour = "red" if dd < 0 else cmap(min(max(dd / 2.0, 0.0), 1.0))
            ax.plot([a[i], b[i]], [a[j], b[j]], color=colour, lw=1 + 2000 * rad / 20)
        ax.set_xlabel("x [m]")
        ax.set_ylabel(name)
        ax.set_aspect("equal")
    axes[0].set_title(f"branch capsules on the Ouster row scan: {t.num_rows} capsules, "
                      f"{int(np.sum(d < 0))} hazards (red), others by clearance 0-2 m")
    fig.tight_layout()
    png = Path(png)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def bench_ouster(png: Path) -> dict:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out, xyz, ground = ouster_run(OUSTER_PCD, Path(tmp))
    capsule_figure(out, xyz, ground, png)
    rep = out["branches_report"]
    return {"png": str(png), "map_points": len(xyz), "ground": int(ground.sum()), "tokens": rep["tokens"],
            "capsules": rep["capsules"], "hazards": rep["hazards"], "by_diameter_mm": rep["capsules_by_diameter_mm"]}


def run_branches_config(run: str | None) -> BranchesConfig:
    """The ``branches`` section of ``data/runs/<run>.yaml`` (the settings the run's own stage used), or the
    defaults without a run."""
    if run is None:
        return BranchesConfig()
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths

    return load_run_config(RunPaths(Path.cwd(), run)).branches


def bench_twins(seeds: list[int], cfg: BranchesConfig, cache: Path) -> dict:
    """The stage on the twin maps of ``seeds`` scored against their cylinders, per twin and pooled."""
    from pipeline.branch_twins import twin_map

    per = []
    for seed in seeds:
        tm = twin_map(seed, cache)
        origin = parse_origin(read_scene(tm.truth)["origin"], "scene.json")
        out, wall, scores = _run_and_score(tm.points, tm.poses, tm.truth, origin, cfg)
        per.append({"seed": seed, "wall_s": round(wall, 1), "report": _summary(out), "scores": scores})
    return {"seeds": seeds, "pooled": pool([p["scores"] for p in per]), "per_twin": per}


def pool(scores: list[dict]) -> dict:
    """Scores of several twins pooled: recall over all their observed cylinders, precision over all capsules,
    errors over all matched capsules (radius) and pairs (clearance), Chamfer the twins' mean."""
    def wmean(key: str, weight) -> float | None:
        rows = [(s[key], weight(s)) for s in scores if s.get(key) is not None and weight(s) > 0]
        return round(sum(v * w for v, w in rows) / sum(w for _, w in rows), 2) if rows else None

    out = {"twins": len(scores), "capsules": sum(s["capsules"] for s in scores),
           "observed_cylinders": sum(s["observed_cylinders"] for s in scores), "recall_observed_pct": {}}
    for k in (ev._label(i) for i in range(len(ev.BINS_MM))):
        rows = [s["recall_by_diameter"].get(k) for s in scores]
        n = sum(r["observed"] for r in rows if r and r["recall_observed_pct"] is not None)
        found = sum(r["observed"] * r["recall_observed_pct"] / 100 for r in rows if r and r["recall_observed_pct"] is not None)
        out["recall_observed_pct"][k] = round(100 * found / n, 1) if n else None
    matched = lambda s: s["capsules"] * (s.get("precision_pct") or 0) / 100
    out |= {"chamfer_mm": round(float(np.mean([s["chamfer_mm"] for s in scores if s.get("chamfer_mm") is not None])), 1),
            "precision_pct": wmean("precision_pct", lambda s: s["capsules"]),
            "radius_mae_mm": wmean("radius_mae_mm", matched), "radius_bias_mm": wmean("radius_bias_mm", matched),
            "clearance_pairs": sum(s.get("clearance_pairs", 0) for s in scores),
            "clearance_mae_mm": wmean("clearance_mae_mm", lambda s: s.get("clearance_pairs", 0)),
            "clearance_bias_mm": wmean("clearance_bias_mm", lambda s: s.get("clearance_pairs", 0)),
            "unsafe_overestimation_pct": wmean("unsafe_overestimation_pct", lambda s: s.get("clearance_pairs", 0))}
    return out


def markdown_table(out: dict) -> str:
    """The scores of every ``run_*``/``twins_*`` entry of ``out`` as one Markdown table."""
    head = ("| data | labeller | capsules | recall 6-10 / 11-20 / 21-40 / 41-94 mm [%] | Chamfer [mm] | precision [%] "
            "| radius MAE [mm] | clearance pairs | clearance MAE [mm] | bias [mm] | unsafe [%] |")
    rows = [head, "|" + "---|" * 11]
    fmt = lambda v: "-" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v))
    for key, val in out.items():
        if not key.startswith(("run", "twins", "true_poses")):
            continue
        kind, _, lab = key.removeprefix("true_").partition("_")
        if kind in ("run", "poses"):
            sc = val["scores"]
            rec = [sc["recall_by_diameter"][k]["recall_observed_pct"] for k in sc["recall_by_diameter"]]
            data = f"{val['run']} ({'true' if kind == 'poses' else 'refined'} poses)"
        else:
            sc = val["pooled"]
            rec = list(sc["recall_observed_pct"].values())
            data = f"twins {val['seeds'][0]}-{val['seeds'][-1]} (true poses)"
        rows.append(f"| {data} | {lab or '-'} | {sc['capsules']} | {' / '.join(fmt(r) for r in rec)} | "
                    f"{fmt(sc.get('chamfer_mm'))} | {fmt(sc.get('precision_pct'))} | {fmt(sc.get('radius_mae_mm'))} | "
                    f"{sc.get('clearance_pairs', 0)} | {fmt(sc.get('clearance_mae_mm'))} | {fmt(sc.get('clearance_bias_mm'))} | "
                    f"{fmt(sc.get('unsafe_overestimation_pct'))} |")
    return "\n".join(rows) + "\n"


def seed_range(text: str) -> list[int]:
    """``A-B`` (inclusive) or ``A,B,C`` -> seeds."""
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", help="also run the stage on this run's artifacts and score it against the twin")
    ap.add_argument("--set", action="append", default=[], help="config override key=value (dotted keys)")
    ap.add_argument("--no-speed", action="store_true", help="skip the speed benchmark")
    ap.add_argument("--ouster", type=Path, help="run on the real Ouster row scan and draw its capsules to this PNG")
    ap.add_argument("--twins", type=seed_range, help="held-out twin seeds A-B (not trained on; >= 2000)")
    ap.add_argument("--cache", type=Path, default=Path("build/branch-twins"), help="where the twins are kept")
    ap.add_argument("--labeller", nargs="+", default=None, choices=("geometric", "mixer"),
                    help="run --run/--twins once per labeller (default: the config's)")
    ap.add_argument("--true-pose-labels", action="store_true",
                    help="with --true-poses: label the map as the small twins are (truth + colour confusion + bands)")
    ap.add_argument("--table", type=Path, help="also write the scores as a Markdown table to this file")
    ap.add_argument("--true-poses", action="store_true",
                    help="with --run: also the stage on a map built with the twin's true poses (perception only)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cfg = with_overrides(run_branches_config(args.run), args.set)
    out = {} if args.no_speed else {"speed": bench_speed(cfg)}
    for lab in args.labeller or [cfg.labeller]:
        c = cfg.model_copy(update={"labeller": lab})
        key = "" if args.labeller is None else f"_{lab}"
        if args.run:
            out["run" + key] = bench_run(args.run, c)
            if args.true_poses:
                out["true_poses" + key] = bench_true_poses(args.run, c, args.true_pose_labels)
        if args.twins:
            out["twins" + key] = bench_twins(args.twins, c, args.cache)
    if args.ouster:
        out["ouster"] = bench_ouster(args.ouster)
    if args.table:
        args.table.write_text(markdown_table(out))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
