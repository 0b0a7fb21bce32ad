"""Where a landmark's position error comes from: the poses or the boxes (issue 11).

Issue 11 asks for landmarks that agree across the two sides of a row to 3 cm. This bench splits the error
into its two sources on a synthetic run. It triangulates every labelled landmark again, from the same
observations, with each combination of:

- **box centres**: the detector's boxes as the landmark observed them; the twin's boxes of the visible part
  of the same apple in the same frames (what a perfect visible-box detector would give); and the twin's
  amodal boxes of the whole apple (what a perfect amodal detector would give);
- **poses**: the twin's true camera poses, or the run's refined poses.

Only observations whose box the identity labelling puts on the landmark's own apple are used, so that
association errors (a box on a neighbour) do not enter; every combination uses the same observations.
The point is the least-squares intersection of the rays (:func:`ray_points`), which has no robust loss: it
shows the error the inputs carry, not what refine's Huber loss leaves of it.

For each combination it prints the error of each apple's first landmark against the true centre (median,
90th percentile) and, for apples with a landmark from each row side, the distance between the two sides'
landmarks (issue 11's cross-side consistency). Reads the twin's truth (evaluation only).

    python -m bench.landmark_budget calib [demo] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from bench.samepass import ROOT, Run, load
from schemas.types import Intrinsics

log = logging.getLogger("bench.landmark_budget")
CENTRES = ("detected", "visible box", "amodal box")
POSES = ("true", "refined")


def ray_points(origin: np.ndarray, direction: np.ndarray, seg: np.ndarray, n: int) -> np.ndarray:
    """The point ``(n, 3)`` closest, in summed squared distance, to the rays of each segment: rays
    ``origin (M, 3) + s direction (M, 3)`` (unit directions), ``seg (M,)`` their segment in ``[0, n)``.
    A segment whose rays are all parallel, or that has none, is NaN."""
    M = np.eye(3)[None] - direction[:, :, None] * direction[:, None, :]
    A = np.zeros((n, 3, 3))
    b = np.zeros((n, 3))
    np.add.at(A, seg, M)
    np.add.at(b, seg, np.einsum("mij,mj->mi", M, origin))
    out = np.full((n, 3), np.nan)
    ok = np.linalg.matrix_rank(A, tol=1e-9) == 3
    out[ok] = np.linalg.solve(A[ok], b[ok][:, :, None])[:, :, 0]
    return out


def world_rays(K, uv: np.ndarray, R_wc: np.ndarray) -> np.ndarray:
    """Unit ENU directions ``(M, 3)`` through pixels ``uv (M, 2)`` of cameras ``R_wc (M, 3, 3)`` (one each;
    :func:`stages.common.projection.world_rays` takes one camera for all), ``K`` an ``Intrinsics``."""
    from stages.common.projection import pixel_rays

    r = np.einsum("mij,mj->mi", R_wc, pixel_rays(K, uv))
    return r / np.linalg.norm(r, axis=1, keepdims=True)


@dataclass(frozen=True)
class Views:
    """The labelled landmarks' own-apple observations: landmark row ``seg``, its true apple ``apple``, the three
    kinds of box centre ``uv[name] (M, 2)`` [px] and both poses ``R_wc[name] (M, 3, 3)``, ``centre[name] (M, 3)``."""

    seg: np.ndarray
    apple: np.ndarray
    uv: dict
    R_wc: dict
    centre: dict


def _truth_centres(truth_dir: Path, frame_id: np.ndarray, apple_id: np.ndarray) -> tuple[dict, np.ndarray]:
    """Centres ``(M, 2)`` of the visible-part and amodal truth boxes of ``apple_id`` in ``frame_id``, and
    which observations have one."""
    cols = ["frame_id", "apple_id", *(f"{p}{c}_px" for p in ("", "full_") for c in ("x1", "y1", "x2", "y2"))]
    tb = {k: v.to_numpy(zero_copy_only=False) for k, v in
          zip(cols, pq.read_table(truth_dir / "boxes.parquet", columns=cols).columns)}
    seen = np.isfinite(tb["x1_px"].astype(np.float64))
    key_t = tb["frame_id"][seen].astype(np.int64) * (1 << 32) + tb["apple_id"][seen].astype(np.int64)
    order = np.argsort(key_t)
    key_o = frame_id.astype(np.int64) * (1 << 32) + apple_id.astype(np.int64)
    pos = np.clip(np.searchsorted(key_t[order], key_o), 0, len(order) - 1)
    hit = key_t[order][pos] == key_o
    row = np.flatnonzero(seen)[order][pos]
    centre = lambda p: np.column_stack([(tb[f"{p}x1_px"][row] + tb[f"{p}x2_px"][row]) / 2,
                                        (tb[f"{p}y1_px"][row] + tb[f"{p}y2_px"][row]) / 2]).astype(np.float64)
    return {"visible box": centre(""), "amodal box": centre("full_")}, hit


def _poses_at(frame_id: np.ndarray, poses) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``R_wc``, centre and found-mask of every ``frame_id`` in ``poses`` (:class:`stages.common.poses.Poses`)."""
    row, found = poses.rows(frame_id)
    row = np.maximum(row, 0)
    return poses.R_wc[row], poses.centre[row], found


def views(run: Run) -> Views:
    """The observations every combination uses, with their box centres and poses."""
    from schemas.ground_truth import read_scene, read_truth
    from schemas.reports.georef import GeorefReport
    from stages.common.poses import Poses
    from stages.refine.evaluate import truth_to_run_enu
    from stages.yieldmap.identity import NONE

    truth_dir = run.art / "simulate" / "work" / "truth"
    order = np.argsort(run.landmark_id)
    pos = np.clip(np.searchsorted(run.landmark_id[order], run.obs["track_id"]), 0, len(order) - 1)
    seg = np.where(run.landmark_id[order][pos] == run.obs["track_id"], order[pos], -1)
    apple = np.where(seg >= 0, run.lab.apple[np.maximum(seg, 0)], NONE)
    fid = run.obs["frame_id"]
    geo = GeorefReport.model_validate(json.loads((run.art / "georef" / "georef.json").read_text()))
    true = Poses.from_table(read_truth(truth_dir, "camera_poses"))
    true = Poses.from_arrays(true.R_wc, truth_to_run_enu(true.centre, read_scene(truth_dir), geo.origin),
                             true.frame_id, true.stamp_ns)
    R_t, c_t, ok_t = _poses_at(fid, true)
    R_r, c_r, ok_r = _poses_at(fid, Poses.from_table(pq.read_table(run.art / "refine" / "poses_refined.parquet")))
    truth_uv, hit = _truth_centres(truth_dir, fid, run.truth.apple_id[np.maximum(apple, 0)])
    xyxy = run.obs["xyxy"]
    use = (apple != NONE) & (run.obs["apple"] == apple) & hit & ok_t & ok_r
    uv = {"detected": ((xyxy[:, :2] + xyxy[:, 2:]) / 2)[use], **{k: v[use] for k, v in truth_uv.items()}}
    return Views(seg[use], apple[use], uv, {"true": R_t[use], "refined": R_r[use]},
                 {"true": c_t[use], "refined": c_r[use]})


def budget(run: Run, K: Intrinsics) -> dict:
    """Landmark error and cross-side distance [m] of every combination of box centres and poses."""
    from stages.yieldmap.identity import cross_side_distances, first_per_apple

    v = views(run)
    n = len(run.landmark_id)
    first = np.flatnonzero(first_per_apple(run.lab))
    q = lambda x, p: float(np.percentile(x, p)) if len(x) else None
    out: dict = {"observations": len(v.seg), "landmarks": int(len(np.unique(v.seg))), "rows": []}
    for c in CENTRES:
        for p in POSES:
            xyz = ray_points(v.centre[p], world_rays(K, v.uv[c], v.R_wc[p]), v.seg, n)
            err = np.linalg.norm(xyz[first] - run.truth.xyz[run.lab.apple[first]], axis=1)
            err = err[np.isfinite(err)]
            cross = cross_side_distances(run.lab, xyz)
            out["rows"].append({"centres": c, "poses": p, "landmarks": len(err),
                                "error_median_m": q(err, 50), "error_p90_m": q(err, 90),
                                "cross_side_apples": len(cross), "cross_side_median_m": q(cross, 50)})
    px = np.linalg.norm(v.uv["detected"] - v.uv["visible box"], axis=1)
    out["detected_vs_visible_box_px_p50_90"] = [q(px, 50), q(px, 90)]
    return out


def _mm(x) -> str:
    return "-" if x is None else f"{1e3 * x:.1f}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="synthetic runs whose stored artifacts are read (data/artifacts/RUN)")
    ap.add_argument("--artifacts", type=Path, default=ROOT / "data" / "artifacts", help="folder of the runs")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    results = {}
    for name in args.runs:
        run = load(name, args.artifacts)
        K = Intrinsics.from_camera_table(pq.read_table(run.art / "ingest" / "camera.parquet"))
        r = results[name] = budget(run, K)
        print(f"{name}: {r['landmarks']} landmarks, {r['observations']} own-apple observations; detected box centre "
              f"to the visible box's: {r['detected_vs_visible_box_px_p50_90'][0]:.2f} px median, "
              f"{r['detected_vs_visible_box_px_p50_90'][1]:.2f} px p90")
        print(f"  {'box centres':<12} {'poses':<8} {'error p50':>10} {'p90 [mm]':>9} {'cross-side p50 [mm]':>20} "
              f"{'apples':>7}")
        for row in r["rows"]:
            print(f"  {row['centres']:<12} {row['poses']:<8} {_mm(row['error_median_m']):>10} "
                  f"{_mm(row['error_p90_m']):>9} {_mm(row['cross_side_median_m']):>20} {row['cross_side_apples']:>7}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
