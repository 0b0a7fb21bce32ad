"""Benchmark of the semantic stage: point projections per second on 1 and 2 workers, against OpenCV's
projectPoints on the same points; and, with ``--demo``, the stage's wall time and peak memory on the demo run,
with its evaluation against the twin's truth (labels IoU and the ablation, clusters, canopy, ground).

    python -m bench.semantic                 # projection throughput
    python -m bench.semantic --demo [--run demo]   # + the stage on the run's artifacts, scored against truth
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from schemas.types import Intrinsics
from stages.semantic.config import FusionConfig
from stages.semantic.fusion import ColumnIndex, candidates, n_candidates, view

ROOT = Path(__file__).resolve().parents[1]
K = Intrinsics(fx=300.0, fy=300.0, cx=256.0, cy=160.0, width=512, height=320)
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _world(n: int, seed: int = 0) -> np.ndarray:
    """A canopy-like slab of ``n`` points 1.2-2.2 m north of cameras driving east along y = 0."""
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(0, 40, n), rng.uniform(1.2, 2.2, n), rng.uniform(-1.5, 1.5, n)]


def projections_per_s(index: ColumnIndex, centres: np.ndarray, workers: int, depth_check: bool,
                      repeats: int = 3) -> float:
    """Map points projected per second by :func:`stages.semantic.fusion.view` over the frames at ``centres``,
    the best of ``repeats`` passes (the machine's cores are shared: the best pass is the least disturbed)."""
    cfg = FusionConfig()

    def run(chunk):
        n = 0
        for c in chunk:
            n += _count(index, c, cfg, depth_check)
        return n

    chunks = np.array_split(centres, workers)
    best = 0.0
    with ThreadPoolExecutor(workers) as ex:
        for _ in range(repeats):
            t = time.perf_counter()
            total = sum(ex.map(run, chunks))
            best = max(best, total / (time.perf_counter() - t))
    return best


def _count(index: ColumnIndex, centre: np.ndarray, cfg: FusionConfig, depth_check: bool) -> int:
    """Points projected in one frame (every candidate goes through Eq. 5-6, the depth check if on)."""
    near = candidates(index, K, R_NORTH, centre, cfg.max_depth_m)
    view(index, K, R_NORTH, centre, cfg, depth_check, near)
    return n_candidates(near)


def opencv_per_s(xyz: np.ndarray, centres: np.ndarray) -> float:
    """The baseline: cv2.projectPoints of the same candidate points per frame."""
    import cv2

    index = ColumnIndex.build(xyz, 1.0)
    cfg = FusionConfig()
    n = 0
    t = time.perf_counter()
    rvec, _ = cv2.Rodrigues(R_NORTH.T)
    for c in centres:
        first, stop = candidates(index, K, R_NORTH, c, cfg.max_depth_m)
        near = index.order[np.concatenate([np.arange(a, b) for a, b in zip(first, stop)])]
        tvec = -R_NORTH.T @ c
        cv2.projectPoints(index.xyz[near], rvec, tvec, K.K, None)
        n += len(near)
    return n / (time.perf_counter() - t)


def bench_projection(n_points: int, n_frames: int) -> dict:
    xyz = _world(n_points)
    index = ColumnIndex.build(xyz, 1.0)
    centres = np.c_[np.linspace(2, 38, n_frames), np.zeros(n_frames), np.zeros(n_frames)]
    out = {"points": n_points, "frames": n_frames}
    for w in (1, 2):
        out[f"numpy_{w}_workers_M_per_s"] = projections_per_s(index, centres, w, depth_check=False) / 1e6
        out[f"numpy_depth_check_{w}_workers_M_per_s"] = projections_per_s(index, centres, w, depth_check=True) / 1e6
    out["opencv_projectPoints_1_worker_M_per_s"] = opencv_per_s(xyz, centres) / 1e6
    return out


def score(run: str, points, clusters, canopy) -> dict:
    """The semantic map of ``run`` against its twin's truth: label IoU per ablation step (the completion's row
    recomputed from the grid's labels), over the points the camera saw, fruit clusters against the apples in the
    map (count error per row and block, matching within 5 cm), canopy errors."""
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas.reports.georef import GeorefReport
    from stages.semantic import evaluate as ev

    art = ROOT / "data" / "artifacts" / run
    truth = art / "simulate" / "work" / "truth"
    origin = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text()).origin.as_tuple()
    true, obj = ev.point_truth(points, truth)
    cs = ev.cluster_score(clusters, points, obj, true, truth, origin)
    steps = ev.ablation(points, true)
    cfg = load_run_config(RunPaths(ROOT, run)).semantic
    completion = cfg.completion
    steps = {**{k: v for k, v in steps.items() if k != "smoothing"},
             "completion": ev.iou(ev.completed_labels(points, completion), true), "smoothing": steps["smoothing"]}
    if cfg.reflectance.enabled:  # the final labels are the smoothing's with the intensity bands after it
        steps["smoothing"] = ev.iou(_smoothed(points, ev.completed_labels(points, completion), cfg), true)
        steps["reflectance"] = ev.iou(points.column("class_id").to_numpy(), true)
    completed = {s: ev.iou(ev.completed_labels(points, completion, s), true) for s in ("projection", "depth_check",
                                                                                        "box_3d")}
    n_obs = points.column("n_observations").to_numpy()
    ground = ev.csf_ground(points)
    return {"ablation_iou_pct": steps,
            "ablation_completed_iou_pct": {**completed, "grid": steps["completion"], "smoothing": steps["smoothing"],
                                           **({"reflectance": steps["reflectance"]} if "reflectance" in steps else {})},
            "observed_iou_pct": ev.observed_iou(points, true),
            "non_ground_points": int((~ground).sum()), "observed_points": int((n_obs > 0).sum()),
            "unlabelled_points": int((points.column("class_id").to_numpy() < 0).sum()),
            "clusters": {"per_row": cs.per_row, "block": cs.block,
                         "block_count_error_pct": ev.count_error_pct(*cs.block),
                         "row_count_error_pct": {r: ev.count_error_pct(*v) for r, v in cs.per_row.items()},
                         "matched": cs.matched, "precision": cs.precision, "recall": cs.recall},
            "canopy": ev.canopy_score(canopy, truth, origin)}


def _smoothed(points, labels: np.ndarray, cfg) -> np.ndarray:
    """``labels`` of the map after the stage's KNN smoothing of its non-ground points (the reflectance row's
    predecessor)."""
    from stages.semantic import evaluate as ev
    from stages.semantic.consistency import knn_smooth

    ground = ev.csf_ground(points)
    xyz = np.stack([points.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    out = labels.copy()
    if cfg.smooth.enabled:
        out[~ground] = knn_smooth(xyz[~ground], labels[~ground], cfg.smooth.k, cfg.smooth.majority, cfg.smooth.threads)
    return out


def score_artifacts(run: str) -> dict:
    """:func:`score` of the semantic stage's artifacts of ``run``."""
    import pyarrow.parquet as pq

    d = ROOT / "data" / "artifacts" / run / "semantic"
    return score(run, *(pq.read_table(d / f"{n}.parquet") for n in ("semantic_points", "fruit_clusters", "canopy")))


def ouster(pcd: Path, png: Path) -> dict:
    """Map build, ground removal and occupancy grid of a single real scan; its ground-plane residual, the share of
    points removed, and a PNG of its occupancy grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stages.common import ground as gr
    from stages.common import lidarmap as lm
    from stages.common.occupancy import GroundHeight, occupancy_grid

    xyz = lm.load_pcd(pcd)
    m = lm.build_map(lm.single_scan(xyz), 0.02, 20, 2.0)
    g = gr.csf_ground(m.xyz, gr.CsfConfig())
    plane, _ = gr.plane_ground(m.xyz, 0.15)
    h = GroundHeight.from_ground(m.xyz[g], 0.5, m.xyz[:, :2]).above(m.xyz[~g])
    occ = occupancy_grid(m.xyz[~g], h, 0.1, 0.15, 2.5, 2)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    o = occ.origin
    ax.imshow(occ.raster(), cmap="Greys", extent=(o[0], o[0] + occ.shape[0] * occ.cell_m, o[1],
                                                   o[1] + occ.shape[1] * occ.cell_m), interpolation="nearest")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Ouster orchard scan: occupied {occ.cell_m} m cells (0.15-2.5 m above ground)")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    return {"points": len(xyz), "voxels": len(m.xyz), "outliers_removed": m.outliers,
            "outlier_share_pct": 100 * m.outliers / len(xyz), "csf_ground_share_pct": 100 * float(g.mean()),
            "plane_ground_share_pct": 100 * float(plane.mean()),
            "csf_vs_plane_iou_pct": 100 * float((g & plane).sum() / max((g | plane).sum(), 1)),
            "csf_ground_plane_residual_m": gr.ground_residual_m(m.xyz, g),
            "occupied_cells": len(occ.ix), "grid_shape": occ.shape, "png": str(png)}


def bench_demo(run: str) -> dict:
    """The stage on the run's artifacts (wall time, peak RSS) and its scores against the twin's truth."""
    import resource

    import pyarrow.parquet as pq

    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas import sensors
    from schemas.table import TableRef
    from stages.semantic.stage import semantic

    paths = RunPaths(ROOT, run)
    art = ROOT / "data" / "artifacts" / run
    cfg = load_run_config(paths).semantic
    t, c = time.perf_counter(), time.process_time()
    work = Path("/tmp") / f"bench-semantic-{run}"
    work.mkdir(exist_ok=True)
    out = semantic(TableRef(str(art / "ingest" / "lidar.parquet"), sensors.LIDAR),
                   pq.read_table(art / "refine" / "poses_refined.parquet"),
                   pq.read_table(art / "detect" / "detections.parquet"),
                   TableRef(str(art / "ingest" / "frames.parquet"), sensors.FRAMES),
                   pq.read_table(art / "ingest" / "camera.parquet"), pq.read_table(art / "ingest" / "transforms.parquet"),
                   pq.read_table(art / "ingest" / "sensor_frames.parquet"), config=cfg, workdir=work)
    wall = time.perf_counter() - t
    cpu = time.process_time() - c
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return {"wall_s": wall, "cpu_s": cpu, "peak_rss_gb": peak_gb, "report": out["semantic_report"],
            **score(run, out["semantic_points"], out["fruit_clusters"], out["canopy"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=2_000_000)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--demo", action="store_true", help="also run the stage on the run's artifacts and score it")
    ap.add_argument("--run", default="demo")
    ap.add_argument("--score", action="store_true", help="only score the run's semantic artifacts against truth")
    ap.add_argument("--ouster", type=Path, help="a PCD scan: map, ground, occupancy; writes --png")
    ap.add_argument("--png", type=Path, default=ROOT / "reports" / "ouster_occupancy.png")
    args = ap.parse_args()
    if args.score:
        print(json.dumps(score_artifacts(args.run), indent=1, default=float))
        return
    if args.ouster:
        args.png.parent.mkdir(parents=True, exist_ok=True)
        print(json.dumps(ouster(args.ouster, args.png), indent=1, default=float))
        return
    res = {"projection": bench_projection(args.points, args.frames)}
    if args.demo:
        res["demo"] = bench_demo(args.run)
    print(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
