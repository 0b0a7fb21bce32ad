"""Second landmarks of an apple on a synthetic run: diagnosis, and the merge rules before/after (issue 11).

Reads a synthetic run's stored artifacts (``track.tracks``, ``georef.frame_poses``, ``ingest.camera``,
``georef.georef``) and runs triangulate -> refine -> yieldmap in this process for each variant of the
merge rules, with the run's own config otherwise:

- ``baseline``: the rules as before issue 11 (triangulate's radius de-duplication, refine's reprojection
  association), fragment and cross-side pairing off;
- ``fragments``: plus the same-pass fragment pairing (:func:`stages.refine.pairing.find_fragments`);
- ``cross_side``: plus the cross-side pairing alone (:func:`stages.refine.pairing.find_cross_side`);
- ``all``: both;
- ``closures``: fragments merged, cross-side pairs as loop-closure factors (both landmarks kept).

Each variant is scored by box identity against the twin's truth (evaluation only: the truth is read
here and in the yieldmap stage's evaluation, never by a merge rule): recall of visible apples,
duplicates (same pass / other side), spurious landmarks, count and mass error against the visible
apples, landmark position error, cross-side distance, pose APE. The diagnosis of the duplicates left
by each variant follows: for same-pass duplicates, whether the two tracks are ever seen in one frame,
the frame gap between them and their 3D distance; for cross-side pairs, the distance and how far a
local median of neighbouring pairs' offsets explains it.

Tune only on ``calib`` (seed 1); the demo is evaluated, never tuned.

    python -m bench.dedup calib [--variants baseline fragments all] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute
import pyarrow.parquet as pq

from bench.run_inputs import refine_lidar_inputs

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class RunInputs:
    tracks: pa.Table
    frame_poses: pa.Table
    camera: pa.Table
    georef: object
    truth: Path
    config: object
    imu: pa.Table


def load(run: str) -> RunInputs:
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas.reports.georef import GeorefReport

    art = ROOT / "data" / "artifacts" / run
    geo = GeorefReport.model_validate(json.loads((art / "georef" / "georef.json").read_text()))
    return RunInputs(pq.read_table(art / "track" / "tracks.parquet"), pq.read_table(art / "georef" / "frame_poses.parquet"),
                     pq.read_table(art / "ingest" / "camera.parquet"), geo, art / "simulate" / "work" / "truth",
                     load_run_config(RunPaths(ROOT, run)), pq.read_table(art / "ingest" / "imu.parquet"))


def variant_configs(cfg, name: str):
    """The triangulate and refine configs of variant ``name`` from the run's ``cfg``: a named variant, or
    ``NAME={...}`` with a JSON object of ``refine.association`` fields (nested for fragments/cross_side)."""
    from stages.refine.config import DuplicatesConfig

    if "=" in name:
        update = json.loads(name.split("=", 1)[1])
    else:
        update = {"fragments": {"enabled": name in ("fragments", "all", "closures")},
                  "cross_side": {"enabled": name in ("cross_side", "all", "closures"),
                                 "mode": "closure" if name == "closures" else "merge"}}
    base = cfg.refine.association.model_dump()
    for k, v in update.items():
        base[k] = {**base[k], **v} if isinstance(v, dict) else v
    return cfg.triangulate, cfg.refine.model_copy(update={"association": DuplicatesConfig(**base)})


def run_variant(inp: RunInputs, name: str) -> dict:
    from stages.refine import refine
    from stages.triangulate import triangulate
    from stages.yieldmap import yield_map

    tri_cfg, ref_cfg = variant_configs(inp.config, name)
    t0 = time.perf_counter()
    tri = triangulate(inp.tracks, inp.frame_poses, inp.camera, config=tri_cfg)
    t1 = time.perf_counter()
    ref = refine(inp.frame_poses, inp.camera, tri["landmarks_init"], tri["observations_init"], inp.truth,
                 config=ref_cfg, georef=inp.georef, imu=inp.imu, tracks=inp.tracks,
                 **refine_lidar_inputs(inp.truth.parents[2]))
    t2 = time.perf_counter()
    ym = yield_map(ref["landmarks_refined"], ref["observations_refined"], ref["poses_refined"], inp.camera,
                   inp.georef, truth=inp.truth, tracks=inp.tracks, config=inp.config.yieldmap)
    t3 = time.perf_counter()
    return {"tri": tri, "ref": ref, "yield": ym, "seconds": {"triangulate": t1 - t0, "refine": t2 - t1,
                                                              "yieldmap": t3 - t2}}


def _xyz(t: pa.Table) -> np.ndarray:
    return np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1).reshape(-1, 3)


def _labels(inp: RunInputs, ids: np.ndarray, obs: pa.Table, poses: pa.Table):
    """Truth (in the run's frame) and each landmark's true apple and row side by box identity."""
    from stages.common.frames import RunFrames
    from stages.yieldmap import identity as idn
    from stages.yieldmap.evaluate import read_truth_in_run_frame

    frames = RunFrames.from_origin(inp.georef.origin, inp.georef.crs_epsg)
    t = read_truth_in_run_frame(inp.truth, frames, 5)
    cam = dict(zip(poses.column("frame_id").to_numpy().tolist(), _xyz(poses)))
    return t, idn.label_landmarks(idn.read_boxes(inp.truth, t.apple_id), obs, ids, cam, t.row, t.lines, 0.1)


def diagnose(inp: RunInputs, lm: pa.Table, obs: pa.Table, poses: pa.Table) -> dict:
    """Same-pass and cross-side duplicates among landmarks ``lm`` by box identity (evaluation only)."""
    ids, xyz = lm.column("track_id").to_numpy(), _xyz(lm)
    t, lab = _labels(inp, ids, obs, poses)
    oid, ofr = obs.column("track_id").to_numpy(), obs.column("frame_id").to_numpy()
    frames_of = {int(k): np.sort(ofr[oid == k]) for k in np.unique(oid)}
    same, cross = [], []
    for a in np.unique(lab.apple[lab.apple >= 0]).tolist():
        rows = np.flatnonzero(lab.apple == a)
        rows = rows[np.lexsort((rows, -lab.votes[rows]))]
        f = rows[0]
        for d in rows[1:]:
            F, D = frames_of[int(ids[f])], frames_of[int(ids[d])]
            rec = {"together": bool(np.isin(D, F).any()), "gap": int(max(D[0] - F[-1], F[0] - D[-1])),
                   "dist": float(np.linalg.norm(xyz[d] - xyz[f])), "apple": a, "off": xyz[d] - xyz[f],
                   "sign": int(lab.side[f])}
            (same if lab.side[d] == lab.side[f] else cross).append(rec)
    q = lambda v: [round(float(x), 3) for x in np.percentile(v, [10, 50, 90])] if len(v) else None
    apart = [r for r in same if not r["together"]]
    diag = {"same_pass": len(same), "same_pass_seen_together": len(same) - len(apart),
            "same_pass_apart_gap_frames_p10_50_90": q([r["gap"] for r in apart]),
            "same_pass_apart_dist_m_p10_50_90": q([r["dist"] for r in apart]),
            "same_pass_together_dist_m_p10_50_90": q([r["dist"] for r in same if r["together"]]),
            "other_side": len(cross), "other_side_dist_m_p10_50_90": q([r["dist"] for r in cross])}
    if len(cross) >= 4:
        # how much of the cross-side offset is a local misalignment: leave-one-out median of the offsets of
        # the other cross-side pairs within 2 m on the same row, oriented from side -1 to side +1
        P = t.xyz[[r["apple"] for r in cross], :2]
        O = np.array([r["off"] * r["sign"] for r in cross])
        row = t.row[[r["apple"] for r in cross]]
        from scipy.spatial import cKDTree

        tree = cKDTree(P)
        res = [np.linalg.norm(O[i] - np.median(O[nb], 0)) for i in range(len(P))
               for nb in [[j for j in tree.query_ball_point(P[i], 2.0) if j != i and row[j] == row[i]]] if len(nb) >= 3]
        diag["other_side_local_median_residual_m"] = round(float(np.median(res)), 3) if res else None
    return diag


def rule_precision(inp: RunInputs) -> dict:
    """Triangulate, one solve, then each association rule alone on that state: how many of its pairs are one
    apple (right), two labelled apples (wrong) or involve a spurious landmark; and the duplicates under the
    fused poses (before any solve)."""
    from stages.refine.covariance import landmark_covariances
    from stages.refine.duplicates import find_duplicates
    from stages.refine.graph import paper_graph
    from stages.refine.pairing import find_cross_side, find_fragments
    from stages.refine.problem import build_problem
    from stages.refine.solvers import SOLVERS
    from stages.refine.state import extract
    from stages.triangulate import triangulate

    tri_cfg, ref_cfg = variant_configs(inp.config, "baseline")
    tri = triangulate(inp.tracks, inp.frame_poses, inp.camera, config=tri_cfg)
    acc = tri["landmarks_init"].filter(pa.compute.equal(tri["landmarks_init"].column("status"), "accepted"))
    out = {"fused_poses": diagnose(inp, acc, tri["observations_init"], inp.frame_poses)}
    p, _ = build_problem(inp.frame_poses, inp.camera, tri["landmarks_init"], tri["observations_init"],
                         inliers_only=ref_cfg.observations == "inliers")
    graph = paper_graph(p, ref_cfg)
    res = SOLVERS.lookup(ref_cfg.solver)(graph, ref_cfg)
    state = extract(res.values, p.n_frames, p.n_landmarks)
    cov = landmark_covariances(graph, res.values)
    _, lab = _labels(inp, p.landmark_id, tri["observations_init"], inp.frame_poses)
    a = ref_cfg.association
    rules = {"reprojection": find_duplicates(p, state, a), "fragments": find_fragments(p, state, cov, a.fragments),
             "cross_side": find_cross_side(p, state, cov, a.cross_side.model_copy(update={"enabled": True}))}
    for name, d in rules.items():
        right = wrong = spurious = 0
        for g in d.groups:
            apple = lab.apple[g]
            for x in apple[1:]:
                if x == apple[0] and x >= 0:
                    right += 1
                elif x >= 0 and apple[0] >= 0:
                    wrong += 1
                else:
                    spurious += 1
        out[name] = {"right": right, "wrong": wrong, "spurious": spurious}
    return out


def score(out: dict) -> dict:
    ev = out["yield"]["yield_summary"]
    ev = ev.model_dump() if hasattr(ev, "model_dump") else ev
    e = ev["evaluation"]
    i = e["identity"]
    poses = out["ref"]["refine_report"]["evaluation"]["poses"]
    return {
        "landmarks": i["landmarks"], "recall": round(i["recall"], 4), "duplicates_share": round(i["duplicates_share"], 4),
        "duplicates_same_pass": i["duplicates_same_pass"], "duplicates_other_side": i["duplicates_other_side"],
        "spurious_share": round(i["spurious_share"], 4), "count_error_pct": round(e["visible"]["count_error_pct"], 2),
        "mass_error_pct": round(e["visible"]["mass_error_pct"], 2),
        "position_error_median_m": round(i["position_error_median_m"], 4),
        "cross_side_distance_median_m": i["cross_side_distance_median_m"] and round(i["cross_side_distance_median_m"], 4),
        "ape_translation_rmse_m": round(poses["refined"]["translation_m"]["rmse"], 4),
        "ape_rotation_rmse_deg": round(poses["refined"]["rotation_deg"]["rmse"], 3),
        "seconds": {k: round(v, 2) for k, v in out["seconds"].items()},
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--variants", nargs="+", default=["baseline", "fragments", "all"])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--rules", action="store_true",
                    help="also: the duplicates under the fused poses, and each rule's pairs at the first solve, "
                         "scored by identity")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    inp = load(args.run)
    table = {}
    for v in args.variants:
        out = run_variant(inp, v)
        r = out["ref"]
        table[v] = {**score(out), "diagnosis": diagnose(inp, r["landmarks_refined"], r["observations_refined"],
                                                        r["poses_refined"])}
        print(v.split("=")[0], json.dumps(table[v]), flush=True)
    if args.rules:
        table["rules_at_first_solve"] = rule_precision(inp)
        print("rules_at_first_solve", json.dumps(table["rules_at_first_solve"]), flush=True)
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
