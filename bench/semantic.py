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
from stages.semantic.fusion import ColumnIndex, view

ROOT = Path(__file__).resolve().parents[1]
K = Intrinsics(fx=300.0, fy=300.0, cx=256.0, cy=160.0, width=512, height=320)
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _world(n: int, seed: int = 0) -> np.ndarray:
    """A canopy-like slab of ``n`` points 1.2-2.2 m north of cameras driving east along y = 0."""
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(0, 40, n), rng.uniform(1.2, 2.2, n), rng.uniform(-1.5, 1.5, n)]


def projections_per_s(index: ColumnIndex, centres: np.ndarray, workers: int, depth_check: bool) -> float:
    """Map points projected per second by :func:`stages.semantic.fusion.view` over the frames at ``centres``."""
    cfg = FusionConfig()

    def run(chunk):
        n = 0
        for c in chunk:
            n += _count(index, c, cfg, depth_check)
        return n

    chunks = np.array_split(centres, workers)
    t = time.perf_counter()
    with ThreadPoolExecutor(workers) as ex:
        total = sum(ex.map(run, chunks))
    return total / (time.perf_counter() - t)


def _count(index: ColumnIndex, centre: np.ndarray, cfg: FusionConfig, depth_check: bool) -> int:
    """Points projected in one frame (every candidate goes through Eq. 5-6, the depth check if on)."""
    from stages.semantic.fusion import candidates

    near = candidates(index, K, R_NORTH, centre, cfg.max_depth_m)
    view(index, K, R_NORTH, centre, cfg, depth_check, near)
    return len(near)


def opencv_per_s(xyz: np.ndarray, centres: np.ndarray) -> float:
    """The baseline: cv2.projectPoints of the same candidate points per frame."""
    import cv2

    index = ColumnIndex.build(xyz, 1.0)
    from stages.semantic.fusion import candidates

    cfg = FusionConfig()
    n = 0
    t = time.perf_counter()
    rvec, _ = cv2.Rodrigues(R_NORTH.T)
    for c in centres:
        near = candidates(index, K, R_NORTH, c, cfg.max_depth_m)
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


def bench_demo(run: str) -> dict:
    """The stage on the run's artifacts (wall time, peak RSS) and its scores against the twin's truth."""
    import resource

    import pyarrow.parquet as pq

    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas import sensors
    from schemas.reports.georef import GeorefReport
    from schemas.table import TableRef
    from stages.semantic import evaluate as ev
    from stages.semantic.stage import semantic

    paths = RunPaths(ROOT, run)
    art = ROOT / "data" / "artifacts" / run
    cfg = load_run_config(paths).semantic
    t = time.perf_counter()
    work = Path("/tmp") / f"bench-semantic-{run}"
    work.mkdir(exist_ok=True)
    out = semantic(TableRef(str(art / "ingest" / "lidar.parquet"), sensors.LIDAR),
                   pq.read_table(art / "refine" / "poses_refined.parquet"),
                   pq.read_table(art / "detect" / "detections.parquet"),
                   TableRef(str(art / "ingest" / "frames.parquet"), sensors.FRAMES),
                   pq.read_table(art / "ingest" / "camera.parquet"), pq.read_table(art / "ingest" / "transforms.parquet"),
                   pq.read_table(art / "ingest" / "sensor_frames.parquet"), config=cfg, workdir=work)
    wall = time.perf_counter() - t
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    truth = art / "simulate" / "work" / "truth"
    geo = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text())
    origin = geo.origin.as_tuple()
    points = out["semantic_points"]
    true, obj = ev.point_truth(points, truth)
    cs = ev.cluster_score(out["fruit_clusters"], points, obj, true, truth, origin)
    return {"wall_s": wall, "peak_rss_gb": peak_gb, "report": out["semantic_report"],
            "ablation_iou_pct": ev.ablation(points, true),
            "clusters": {"per_row": cs.per_row, "block": cs.block,
                         "block_count_error_pct": ev.count_error_pct(*cs.block),
                         "row_count_error_pct": {r: ev.count_error_pct(*v) for r, v in cs.per_row.items()},
                         "matched": cs.matched, "precision": cs.precision, "recall": cs.recall},
            "canopy": ev.canopy_score(out["canopy"], truth, origin)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=2_000_000)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--demo", action="store_true", help="also run the stage on the run's artifacts and score it")
    ap.add_argument("--run", default="demo")
    args = ap.parse_args()
    res = {"projection": bench_projection(args.points, args.frames)}
    if args.demo:
        res["demo"] = bench_demo(args.run)
    print(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
