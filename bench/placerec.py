"""Place-recognition speed: query time per keyframe against a 100k-entry index, Scan Context ms per scan.

Index: ``--entries`` synthetic database entries (Scan Contexts built from random sparse height grids, so
their ring keys and column-shift re-ranking cost what real ones do; learned 256-d descriptors drawn at
random). Each query is one keyframe at a time (online re-localisation), on one thread, timed as CPU time
(the machine is shared; wall time swings with the other load). Compared on the
same entries and queries:

- Scan Context: ring-key search (FAISS flat L2 / FAISS IVF-PQ / brute-force numpy) + column-shift re-rank
  of the 10 candidates (the stage's pipeline),
- a learned 256-d descriptor: FAISS flat / IVF-PQ / brute-force numpy (no re-rank),

with the share of queries whose top-1 equals the exact search's (what IVF-PQ's approximation costs).
Descriptor time: Scan Context of twin LiDAR scans (demo preset, 16 beams) and of the real Ouster OS1-128 scan
(65k points, ../shared/data/orchard_lidar_ouster, MIT, Alcorn & Schwartz 2024).

    python -m bench.placerec                       # 100k entries, 300 queries
    python -m bench.placerec --entries 20000 --queries 100 --json /tmp/placerec.json
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from stages.placerec.config import IndexConfig, ScanContextConfig
from stages.placerec.index import build_index, search
from stages.placerec.retrieve import retrieve
from stages.placerec.scancontext import ring_key, scan_context

log = logging.getLogger("bench.placerec")
OUSTER = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "orchard_lidar_ouster" / "orchard_colored.pcd"


def synthetic_contexts(n: int, cfg: ScanContextConfig, seed: int) -> np.ndarray:
    """``(n, rings, sectors)`` float32: heights 0-5 m, 60 % of bins empty (as in a 16-beam orchard scan)."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, cfg.rings, cfg.sectors), np.float32)
    for a in range(0, n, 10_000):
        b = min(a + 10_000, n)
        h = rng.uniform(0, 5, (b - a, cfg.rings, cfg.sectors)).astype(np.float32)
        out[a:b] = h * (rng.random(h.shape) > 0.6)
    return out


def _per_query_ms(fn, queries) -> float:
    """CPU milliseconds per call of ``fn(i)`` (one thread: on a shared machine CPU time is the steady figure)."""
    t0 = time.process_time()
    for i in range(len(queries)):
        fn(i)
    return 1e3 * (time.process_time() - t0) / len(queries)


def _brute(db: np.ndarray, db_sq: np.ndarray, q: np.ndarray, k: int) -> np.ndarray:
    d = db_sq - 2.0 * (db @ q)
    part = np.argpartition(d, k)[:k]
    return part[np.argsort(d[part], kind="stable")]


def bench_index(entries: int, queries: int, seed: int) -> dict:
    cfg = ScanContextConfig()
    sc = synthetic_contexts(entries, cfg, seed)
    keys = ring_key(sc)
    pick = np.random.default_rng(seed + 1).choice(entries, queries, replace=False)
    # a query is a database place seen again: its context with 10 % of the bins re-drawn
    noise = np.random.default_rng(seed + 2)
    q_sc = sc[pick].copy()
    redraw = noise.random(q_sc.shape) < 0.1
    q_sc[redraw] = noise.uniform(0, 5, redraw.sum()).astype(np.float32) * (noise.random(redraw.sum()) > 0.6)
    q_keys = ring_key(q_sc)
    out: dict = {"entries": entries, "queries": queries}

    flat = build_index(keys, IndexConfig(kind="flat"))
    ivf = build_index(keys, IndexConfig(kind="ivfpq", pq_m=10, seed=seed))
    exact = retrieve(flat, q_keys, 1, query_sc=q_sc, ref_sc=sc).ids[:, 0]
    db_sq = (keys.astype(np.float64) ** 2).sum(1)

    def sc_numpy(i: int) -> np.ndarray:
        from stages.placerec.scancontext import shift_distance

        cand = _brute(keys, db_sq, q_keys[i], ScanContextConfig().candidates)
        d, _ = shift_distance(q_sc[i], sc[cand])
        return cand[np.argmin(d)]

    rows = {}
    for name, index in (("faiss_flat", flat), ("faiss_ivfpq", ivf)):
        top = np.array([retrieve(index, q_keys[i:i + 1], 1, query_sc=q_sc[i:i + 1], ref_sc=sc).ids[0, 0]
                        for i in range(queries)])
        ms = _per_query_ms(lambda i, ix=index: retrieve(ix, q_keys[i:i + 1], 5, query_sc=q_sc[i:i + 1], ref_sc=sc),
                           q_keys)
        rows[name] = {"ms_per_query": ms, "top1_as_exact": float(np.mean(top == exact)),
                      "top1_is_true_place": float(np.mean(top == pick))}
    top = np.array([sc_numpy(i) for i in range(queries)])
    rows["numpy_brute"] = {"ms_per_query": _per_query_ms(sc_numpy, q_keys), "top1_as_exact": float(np.mean(top == exact)),
                           "top1_is_true_place": float(np.mean(top == pick))}
    out["scan_context_ring_key_plus_rerank"] = rows

    rng = np.random.default_rng(seed + 3)
    db = rng.normal(size=(entries, 256)).astype(np.float32)
    db /= np.linalg.norm(db, axis=1, keepdims=True)
    q = db[pick] + rng.normal(0, 0.02, (queries, 256)).astype(np.float32)
    lflat = build_index(db, IndexConfig(kind="flat"))
    livf = build_index(db, IndexConfig(kind="ivfpq", pq_m=32, seed=seed))
    ex = search(lflat, q, 1)[1][:, 0]
    db_sq = (db.astype(np.float64) ** 2).sum(1)
    rows = {}
    for name, index in (("faiss_flat", lflat), ("faiss_ivfpq", livf)):
        top = search(index, q, 1)[1][:, 0]
        rows[name] = {"ms_per_query": _per_query_ms(lambda i, ix=index: search(ix, q[i:i + 1], 5), q),
                      "top1_as_exact": float(np.mean(top == ex)), "top1_is_true_place": float(np.mean(top == pick))}
    top = np.array([_brute(db, db_sq, q[i], 1)[0] for i in range(queries)])
    rows["numpy_brute"] = {"ms_per_query": _per_query_ms(lambda i: _brute(db, db_sq, q[i], 5), q),
                           "top1_as_exact": float(np.mean(top == ex)), "top1_is_true_place": float(np.mean(top == pick))}
    out["learned_256d"] = rows
    return out


def bench_descriptor(scans: int) -> dict:
    cfg = ScanContextConfig()
    from sim import preset
    from sim.scans import keyframe_scans

    ks = keyframe_scans(preset("demo").model_copy(
        update={"traversal": preset("demo").traversal.model_copy(update={"max_duration_s": scans / 2.5})}), 1000)
    pts = ks.points[:scans]
    out = {"twin_scans": len(pts), "twin_points_per_scan": float(np.mean([len(p) for p in pts])),
           "twin_ms_per_scan": _per_query_ms(lambda i: scan_context(pts[i], cfg), pts)}
    if OUSTER.is_file():
        import open3d as o3d

        real = np.asarray(o3d.io.read_point_cloud(str(OUSTER)).points, np.float32)
        reps = [real] * 20
        out["ouster_points"] = len(real)
        out["ouster_ms_per_scan"] = _per_query_ms(lambda i: scan_context(reps[i], cfg), reps)
    else:
        log.warning("real Ouster scan not found at %s: its descriptor time is left out", OUSTER)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--entries", type=int, default=100_000)
    ap.add_argument("--queries", type=int, default=300)
    ap.add_argument("--scans", type=int, default=60, help="twin scans timed for the descriptor")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname).1s %(name)s: %(message)s")
    import faiss

    faiss.omp_set_num_threads(1)
    with threadpool_limits(1):
        res = {"index": bench_index(a.entries, a.queries, a.seed), "descriptor": bench_descriptor(a.scans)}
    for family in ("scan_context_ring_key_plus_rerank", "learned_256d"):
        print(f"{family} ({a.entries} entries, one query at a time, 1 thread):")
        for name, r in res["index"][family].items():
            print(f"  {name:<12} {r['ms_per_query']:7.3f} ms/query  top-1 = exact's {r['top1_as_exact']:.3f}  "
                  f"top-1 = true place {r['top1_is_true_place']:.3f}")
    d = res["descriptor"]
    print(f"Scan Context: twin {d['twin_ms_per_scan']:.2f} ms/scan ({d['twin_points_per_scan']:.0f} points)"
          + (f", real Ouster {d['ouster_ms_per_scan']:.2f} ms/scan ({d['ouster_points']} points)"
             if "ouster_ms_per_scan" in d else ""))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
