"""Place-recognition Recall@1/@5 on held-out twin orchards recorded on two dates (paper 001's protocol).

Each orchard seed (default 2000 and 2001: never trained on; `orchard train-placerec` uses 1000+ and refuses
nothing above, so keep the two ranges apart) is recorded on its first date and a month later (fruit grown,
some dropped, a sparser canopy, the drive reversed, another recording seed: sim.scans.twin_dates). Every
keyframe of one date in a row segment (a corridor) queries the other date's keyframes; a retrieval is correct
when it lies within 10 m of the query and in the same corridor (truth positions and corridors: evaluation
code may read the truth). Rows: Scan Context (the stage's default), SCDCE-3D and the mean-pooling baseline
(weights from `orchard train-placerec`); columns: Recall@1, Recall@5, descriptor CPU ms per scan; then
Recall@1 per date pair, per segment, and the top-1 heat table of query corridor vs retrieved corridor.

    python -m bench.placerec_recall                         # committed weights, seeds 2000 2001
    python -m bench.placerec_recall --weights /tmp/w --seeds 2000 --json /tmp/recall.json
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from sim import preset
from sim.scans import cached_twin_dates
from stages.placerec.config import PlacerecConfig
from stages.placerec.describe import describe
from stages.placerec.index import build_index
from stages.placerec.learned import WEIGHTS_DIR, describe_learned, load_model
from stages.placerec.retrieve import retrieve

log = logging.getLogger("bench.placerec_recall")
METHODS = ("scan_context", "scdce3d", "mean_pool")
NAMES = {"scan_context": "Scan Context", "scdce3d": "SCDCE-3D", "mean_pool": "mean-pool"}


def _describe(method: str, points: list[np.ndarray], models: dict, sc_range_m: float) -> tuple[object, float]:
    cfg = PlacerecConfig(descriptor=method, scan_context={"max_range_m": sc_range_m})
    t0 = time.process_time()
    if method == "scan_context":
        d = describe(points, cfg)
    else:
        d = describe_learned(points, cfg, model=models[method])
    return d, 1e3 * (time.process_time() - t0) / max(len(points), 1)


def _matches(method: str, q, db, top_k: int = 5) -> np.ndarray:
    index = build_index(db.keys if method == "scan_context" else db, PlacerecConfig().index)
    if method == "scan_context":
        return retrieve(index, q.keys, top_k, query_sc=q.descriptors, ref_sc=db.descriptors).ids
    return retrieve(index, q, top_k).ids


def evaluate(seeds: list[int], weights: Path, cache: Path | None, radius_m: float = 10.0,
             methods: tuple[str, ...] = METHODS, sc_range_m: float = 20.0) -> dict:
    models = {m: load_model(m, weights / f"{m}.pt") for m in methods if m != "scan_context"}
    res: dict = {"seeds": seeds, "radius_m": radius_m, "methods": list(methods), "pairs": {},
                 "ms_per_scan": {m: [] for m in methods}, "per_segment": {m: {} for m in methods},
                 "heat": {m: {} for m in methods}}
    hits = {m: {"r1": [], "r5": []} for m in methods}
    for seed in seeds:
        dates = cached_twin_dates(preset("demo"), seed, cache)
        xy = [k.T_world_lidar[:, :2, 3] for k in dates]
        corr = [k.corridor for k in dates]
        desc = {}
        for m in methods:
            desc[m] = []
            for k in dates:
                d, ms = _describe(m, k.points, models, sc_range_m)
                desc[m].append(d)
                res["ms_per_scan"][m].append(ms)
        for qi, di in ((1, 0), (0, 1)):
            pair = f"{seed}: {'later' if qi else 'first'} vs {'first' if qi else 'later'}"
            q_ok = corr[qi] >= 0
            for m in methods:
                qd = desc[m][qi]
                ids = _matches(m, qd, desc[m][di])[q_ok]
                dist = np.linalg.norm(xy[qi][q_ok][:, None] - xy[di][np.maximum(ids, 0)], axis=-1)
                good = (ids >= 0) & (dist <= radius_m) & (corr[di][np.maximum(ids, 0)] == corr[qi][q_ok][:, None])
                r1, r5 = good[:, 0], good.any(1)
                hits[m]["r1"].append(r1)
                hits[m]["r5"].append(r5)
                res["pairs"].setdefault(pair, {})[m] = {"queries": int(q_ok.sum()), "R@1": float(r1.mean()),
                                                        "R@5": float(r5.mean())}
                for c in np.unique(corr[qi][q_ok]):
                    res["per_segment"][m].setdefault(int(c), []).append(r1[corr[qi][q_ok] == c])
                    top = corr[di][np.maximum(ids[corr[qi][q_ok] == c, 0], 0)]
                    row = res["heat"][m].setdefault(int(c), {})
                    for t in top.tolist():
                        row[int(t)] = row.get(int(t), 0) + 1
    res["summary"] = {m: {"R@1": float(np.concatenate(hits[m]["r1"]).mean()),
                          "R@5": float(np.concatenate(hits[m]["r5"]).mean()),
                          "ms_per_scan": float(np.mean(res["ms_per_scan"][m])),
                          "queries": len(np.concatenate(hits[m]["r1"]))} for m in methods}
    res["per_segment"] = {m: {c: float(np.concatenate(v).mean()) for c, v in sorted(seg.items())}
                          for m, seg in res["per_segment"].items()}
    return res


def markdown(res: dict) -> str:
    methods = res["methods"]
    lines = [(f"orchard seeds {res['seeds']}, two dates each, both directions; correct = within "
              f"{res['radius_m']:g} m and same corridor"), "", "| method | R@1 | R@5 | ms per scan (CPU) |",
             "| --- | --- | --- | --- |"]
    for m in methods:
        s = res["summary"][m]
        lines.append(f"| {NAMES[m]} | {s['R@1']:.3f} | {s['R@5']:.3f} | {s['ms_per_scan']:.1f} |")
    lines += ["", "R@1 / R@5 per query-vs-database date pair:", "",
              "| pair | queries | " + " | ".join(NAMES[m] for m in methods) + " |", "| --- " * (len(methods) + 2) + "|"]
    for pair, r in res["pairs"].items():
        lines.append(f"| {pair} | {r['scan_context']['queries']} | "
                     + " | ".join(f"{r[m]['R@1']:.3f} / {r[m]['R@5']:.3f}" for m in methods) + " |")
    segs = sorted({c for m in methods for c in res["per_segment"][m]})
    lines += ["", "R@1 per segment (corridor = 2 x fruit row + side):", "",
              "| corridor | " + " | ".join(NAMES[m] for m in methods) + " |", "| --- " * (len(methods) + 1) + "|"]
    for c in segs:
        lines.append(f"| {c} | " + " | ".join(f"{res['per_segment'][m].get(c, float('nan')):.3f}" for m in methods)
                     + " |")
    for m in methods:
        heat = res["heat"][m]
        cols = sorted({t for row in heat.values() for t in row})
        lines += ["", (f"{NAMES[m]}: top-1 heat table, query corridor (rows) vs retrieved corridor (columns), "
                       "counts:"), "", "| q \\ r | " + " | ".join(str(c) for c in cols) + " |",
                  "| --- " * (len(cols) + 1) + "|"]
        for c in sorted(heat):
            lines.append(f"| {c} | " + " | ".join(str(heat[c].get(t, 0)) for t in cols) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[2000, 2001])
    ap.add_argument("--weights", type=Path, default=WEIGHTS_DIR)
    ap.add_argument("--cache", type=Path, default=None, help="keep the twins' scans here (sim.scans cache)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--sc-range", type=float, default=20.0, help="Scan Context max_range_m [m]")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname).1s %(name)s: %(message)s")
    import torch

    torch.set_num_threads(1)
    res = evaluate(a.seeds, a.weights, a.cache, methods=tuple(a.methods), sc_range_m=a.sc_range)
    print(markdown(res))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
