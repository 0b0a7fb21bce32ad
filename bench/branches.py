"""Benchmark of the branches stage: ms per 65,536-point frame on 1 and 2 workers, beside Open3D's covariance
estimate on the same points; and (``--run``) the stage on a run's artifacts scored against its twin's truth.

    python -m bench.branches                       # speed on a synthetic 65,536-point frame
    python -m bench.branches --run calib           # + the stage on calib's artifacts, scored against truth
    python -m bench.branches --run calib --set capsules.min_linearity=0.7   # a config change (tuning on calib)

The paper reports 28.4 ms per 65,536-point frame on a Jetson Orin NX GPU (tokenisation 6.1 ms of it); this is
the geometric baseline on the CPU, with no learned mixer.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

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


def bench_run(run: str, cfg: BranchesConfig) -> dict:
    """The stage on ``data/artifacts/<run>``'s semantic map and refined poses (wall time) and its scores."""
    art = Path("data/artifacts") / run
    ref = TableRef(str(art / "semantic" / "semantic_points.parquet"), SEMANTIC_POINTS)
    poses_t = pq.read_table(art / "refine" / "poses_refined.parquet")
    t0 = time.perf_counter()
    out = st.branches(ref, poses_t, config=cfg)
    wall = time.perf_counter() - t0
    poses = Poses.from_table(poses_t)
    order = np.argsort(poses.stamp_ns, kind="stable")
    sw = cl.sweep(poses.centre[order], poses.stamp_ns[order], cfg.vehicle)
    origin = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text()).origin.as_tuple()
    points = ref.read(columns=["x_m", "y_m", "z_m", "scan_id", "point_index"])
    scores = ev.score(out["branch_capsules"], points, art / "simulate" / "work" / "truth", origin, sw, cfg.vehicle)
    return {"run": run, "wall_s": round(wall, 1), "report": {k: out["branches_report"][k] for k in
                                                            ("tokens", "capsules", "hazards")}, "scores": scores}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", help="also run the stage on this run's artifacts and score it against the twin")
    ap.add_argument("--set", action="append", default=[], help="config override key=value (dotted keys)")
    ap.add_argument("--no-speed", action="store_true", help="skip the speed benchmark")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cfg = with_overrides(BranchesConfig(), args.set)
    out = {} if args.no_speed else {"speed": bench_speed(cfg)}
    if args.run:
        out["run"] = bench_run(args.run, cfg)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
