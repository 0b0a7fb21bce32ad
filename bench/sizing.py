"""Per-apple sizing against the twin's truth: the paper's sizing against the run's, on one run's artifacts.

Runs the yield stage on a synthetic run's refined landmarks (``data/artifacts/NAME/``, after ``orchard run
NAME --until refine``) with the paper's size settings, with each step of the run's, with the run's config and
with each ``--variant`` (JSON ``yieldmap`` overrides on top of the run's config), and prints per variant the
truth comparison of its ``yield_summary``: the radius error paired by identity (each apple's first landmark,
:func:`stages.yieldmap.identity.radius_errors`) and by nearest neighbour, the visible mass error and the
diameter spread. Then, per view (every inlier observation of a landmark on a true apple, the apple by box
identity), the log ratio of the view's radius to the apple's true radius: by box source (detected or
propagated), by whether the box touches another, and by detector score: the table behind the size settings'
defaults (:mod:`stages.yieldmap.views`, :mod:`stages.yieldmap.box_response`).

    python -m bench.sizing calib
    python -m bench.sizing calib --variant slope0='{"size": {"score_slope": 0}}'
"""

from __future__ import annotations

import argparse
import json
import logging
from itertools import pairwise
from pathlib import Path

import numpy as np

PAPER = {"size": {"top_views": 15, "detected_only": False, "touch_gap_px": None, "score_slope": 0.0,
                  "box_scale": 1.0}}
"""the sizing before issue 12's item 3: the 15 largest boxes, every box, no correction"""
STEPS = {
    "paper": PAPER,
    "+ detected boxes only": {"size": {**PAPER["size"], "detected_only": True}},
    "+ no touching boxes": {"size": {**PAPER["size"], "detected_only": True, "touch_gap_px": 1.0}},
    "+ all measured views": {"size": {**PAPER["size"], "detected_only": True, "touch_gap_px": 1.0,
                                      "top_views": 50}},
    "+ run's own score slope, scale 1.1": {"size": {"top_views": 50, "score_slope": None, "box_scale": 1.1}},
}
SCORE_BINS = np.linspace(0.55, 1.0, 10)


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def _row(name: str, summary) -> str:
    e = summary.evaluation
    idr, nn = e.radius_by_identity, e.matched
    f = lambda v, p=2: "-" if v is None else f"{v:+.{p}f}" if p == 2 else f"{v:.{p}f}"
    return (f"{name:38s} {idr.radius_mae_mm:6.2f} {f(idr.radius_bias_mm):>6s} {idr.radius_median_abs_mm:6.2f} "
            f"{nn.radius_mae_mm:6.2f} {f(nn.radius_bias_mm):>6s} {f(e.visible.mass_error_pct):>7s} "
            f"{f(e.visible.count_error_pct):>7s} {summary.diameter_robust_cv:6.3f} {e.diameter_robust_cv_truth:6.3f} "
            f"{f(summary.size.score_slope, 3):>6s}")


def per_view(art: Path, truth: Path, frames, intr) -> dict:
    """Per-view log(view radius / true radius) of the inlier observations of landmarks on true apples."""
    import pyarrow.parquet as pq

    from stages.common.poses import Poses
    from stages.yieldmap import identity
    from stages.yieldmap.evaluate import read_truth_in_run_frame
    from stages.yieldmap.size import view_radius
    from stages.yieldmap.views import observation_scores, touching

    t = read_truth_in_run_frame(truth, frames, 5)
    obs = pq.read_table(art / "refine" / "observations_refined.parquet")
    lm = pq.read_table(art / "refine" / "landmarks_refined.parquet").sort_by("track_id")
    tracks = pq.read_table(art / "track" / "tracks.parquet")
    poses = Poses.from_table(pq.read_table(art / "refine" / "poses_refined.parquet"))
    ids = lm.column("track_id").to_numpy()
    xyz = np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    col = {c: obs.column(c).to_numpy(zero_copy_only=False) for c in
           ("track_id", "frame_id", "u_px", "v_px", "w_px", "h_px", "inlier")}
    row = np.searchsorted(ids, col["track_id"])
    known = (row < len(ids)) & (ids[np.minimum(row, len(ids) - 1)] == col["track_id"])
    boxes = identity.read_visible_boxes(truth, t.apple_id)
    xyxy = np.column_stack([col["u_px"] - col["w_px"] / 2, col["v_px"] - col["h_px"] / 2,
                            col["u_px"] + col["w_px"] / 2, col["v_px"] + col["h_px"] / 2])
    apple = identity.observation_apples(boxes, col["frame_id"], xyxy, 0.1)
    prow, has_pose = poses.rows(col["frame_id"])
    use = known & has_pose & col["inlier"] & (apple != identity.NONE)
    cam = poses.to_camera(xyz[row[use]], prow[use]).reshape(-1, 3)
    front = cam[:, 2] > 0.05
    idx = np.flatnonzero(use)[front]
    r = view_radius(col["w_px"][idx], col["h_px"][idx], cam[front], intr.fx, intr.fy)
    lr = np.log(r * 1000.0 / t.radius_mm[apple[idx]])
    score = observation_scores(obs, tracks)[idx]
    touch = touching(obs, 1.0)[idx]
    stats = lambda m: {"views": int(m.sum()), "mean": float(np.mean(lr[m])) if m.any() else None,
                       "sd": float(np.std(lr[m])) if m.any() else None}
    budget = _budget(truth, t, apple[idx], col["frame_id"][idx], row[idx], cam[front], intr)
    detected = np.isfinite(score)
    by_score = {f"[{a:.2f}, {b:.2f})": stats(detected & (score >= a) & (score < b))
                for a, b in pairwise(SCORE_BINS)}
    return {"detected": stats(detected), "propagated": stats(~detected), "touching": stats(touch),
            "not touching": stats(~touch), "detected, by score": by_score, "budget": budget}


def _budget(truth: Path, t, apple: np.ndarray, frame_id: np.ndarray, landmark: np.ndarray, cam: np.ndarray,
            intr) -> dict:
    """Per-landmark radius MAE [mm] (median over its views, against its majority apple) from the twin's own boxes
    at the landmark's position: the whole (amodal) box leaves only the landmark's depth error, the visible-pixel
    box adds the occlusion; the detector's box is what the stage gets."""
    from schemas.ground_truth import read_truth
    from stages.yieldmap.size import view_radius

    b = read_truth(truth, "boxes")
    key = lambda f, a: f.astype(np.int64) * (1 << 32) + a
    bkey = key(b.column("frame_id").to_numpy(), b.column("apple_id").to_numpy())
    order = np.argsort(bkey)
    q = key(frame_id, t.apple_id[apple])
    pos = np.clip(np.searchsorted(bkey[order], q), 0, len(order) - 1)
    ok = bkey[order][pos] == q
    rowb = order[pos[ok]]
    get = lambda c: b.column(c).to_numpy(zero_copy_only=False).astype(np.float64)[rowb]
    out = {}
    for name, (x1, y1, x2, y2) in (("whole box, landmark depth", ("full_x1_px", "full_y1_px", "full_x2_px",
                                                                    "full_y2_px")),
                                   ("visible box, landmark depth", ("x1_px", "y1_px", "x2_px", "y2_px"))):
        r = view_radius(get(x2) - get(x1), get(y2) - get(y1), cam[ok], intr.fx, intr.fy) * 1000.0
        good = np.isfinite(r)
        lm, err = landmark[ok][good], (r - t.radius_mm[apple[ok]])[good]
        per = [np.median(err[lm == k]) for k in np.unique(lm)]
        out[name] = float(np.mean(np.abs(per)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a synthetic run with artifacts up to refine, e.g. calib")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                    help="yieldmap overrides on top of the run's config; repeatable")
    ap.add_argument("--artifacts", type=Path, help="artifact root (default: the project's data/artifacts)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname).1s %(name)s: %(message)s")

    import pyarrow.parquet as pq

    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas.reports.georef import GeorefReport
    from schemas.types import Intrinsics
    from stages.common.frames import RunFrames
    from stages.yieldmap import YieldConfig, yield_map

    paths = RunPaths(Path.cwd(), a.run)
    cfg = load_run_config(paths)
    art = (a.artifacts / a.run) if a.artifacts else paths.artifacts
    truth = art / "simulate" / "work" / "truth"
    table = lambda stage, name: pq.read_table(art / stage / f"{name}.parquet")
    geo = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text())
    inputs = {"landmarks_refined": table("refine", "landmarks_refined"),
              "observations": table("refine", "observations_refined"),
              "poses_refined": table("refine", "poses_refined"), "camera": table("ingest", "camera"),
              "georef": geo, "truth": truth, "tracks": table("track", "tracks")}
    base = cfg.yieldmap.model_dump()
    variants = dict(STEPS)
    variants["run config"] = {}
    for v in a.variant:
        name, _, text = v.partition("=")
        variants[name] = json.loads(text)
    print(f"run {a.run}: identity-paired (id) and nearest-neighbour (nn) radius error [mm], visible mass and "
          "count error [%], diameter robust CV (map, truth), score slope used")
    print(f"{'variant':38s} {'id MAE':>6s} {'bias':>6s} {'median':>6s} {'nn MAE':>6s} {'bias':>6s} {'mass %':>7s} "
          f"{'count%':>7s} {'CV':>6s} {'CV tru':>6s} {'slope':>6s}")
    for name, over in variants.items():
        config = YieldConfig.model_validate(_merge(base, over))
        out = yield_map(**inputs, config=config)
        print(_row(name, out["yield_summary"]))
    frames = RunFrames.from_origin(geo.origin, geo.crs_epsg)
    views = per_view(art, truth, frames, Intrinsics.from_camera_table(inputs["camera"]))
    print("\nper view: ln(view radius / true radius), exact silhouette model, the boxes as detected")
    for name, mae in views.pop("budget").items():
        print(f"  per-landmark radius MAE from the twin's {name}: {mae:.2f} mm")
    for key, s in views.items():
        if key == "detected, by score":
            for b, st in s.items():
                print(f"  detected, score {b:14s} views {st['views']:6d}  mean {st['mean'] or float('nan'):+.3f}  "
                      f"sd {st['sd'] or float('nan'):.3f}")
        else:
            print(f"  {key:31s} views {s['views']:6d}  mean {s['mean'] or float('nan'):+.3f}  "
                  f"sd {s['sd'] or float('nan'):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
