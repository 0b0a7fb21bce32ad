"""Where the refined rotation error comes from, on a synthetic run's artifacts (issue 11, items 3 and 6).

Refines a run's triangulated detector tracks (``data/artifacts/NAME/``, after ``orchard run NAME``) with the
run's refine config and with each ``--variant`` (JSON refine overrides on top of it), and for the fused and
every refined trajectory prints, against the twin's true camera poses:

* rotation and translation APE RMSE (the stage's evo evaluation);
* the rotation error split into a constant part (the mean rotation, world frame: a gauge, extrinsic or
  evaluation-frame offset would show here) and what varies along the run, and per camera axis (x right:
  along the rows for the twin's side-looking camera, y down: heading, z forward: tilt across the row);
* rotation and translation RMSE by how many landmark observations the frame has (0: headland turns and gaps,
  where only the between factors and the GNSS priors hold a pose);
* the yield stage's identity table (recall, duplicates by cause, spurious, per-apple position error);
* how far the fused displacement over W frames, in the first frame's camera axes (what a between factor
  measures), is off the true one, against the random walk the between sigmas claim (sigma sqrt(W)): the
  derivation of the run files' ``between_translation_sigma_m``.

    python -m bench.refine_rotation calib
    python -m bench.refine_rotation calib --variant paper='{"between_cross_sigma_m": null}'
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

OBS_BINS = ((0, 1), (1, 10), (10, None))
"""frames by their count of observations of refined landmarks: [lo, hi)"""


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def rotation_split(R: np.ndarray, R_true: np.ndarray) -> dict:
    """The rotation error ``R R_true^T`` [deg]: RMSE, the mean rotation's angle and the RMSE left after
    removing it, and the RMS per camera axis of ``R_true^T R``."""
    from scipy.spatial.transform import Rotation

    world = Rotation.from_matrix(np.einsum("nij,nkj->nik", R, R_true))
    body = np.degrees(Rotation.from_matrix(np.einsum("nji,njk->nik", R_true, R)).as_rotvec())
    mean = world.mean()
    left = np.degrees(np.linalg.norm((mean.inv() * world).as_rotvec(), axis=1))
    ang = np.degrees(np.linalg.norm(world.as_rotvec(), axis=1))
    rms = lambda a: float(np.sqrt(np.mean(np.square(a)))) if len(a) else float("nan")
    return {"rmse": rms(ang), "constant": float(np.degrees(np.linalg.norm(mean.as_rotvec()))), "varying": rms(left),
            "x": rms(body[:, 0]), "y": rms(body[:, 1]), "z": rms(body[:, 2])}


def by_observations(ang: np.ndarray, dist: np.ndarray, n_obs: np.ndarray) -> dict:
    out = {}
    for lo, hi in OBS_BINS:
        m = (n_obs >= lo) & (n_obs < (hi if hi is not None else np.inf))
        out[f"{lo}-{hi or ''}"] = (int(m.sum()), float(np.sqrt(np.mean(ang[m] ** 2))) if m.any() else float("nan"),
                                   float(np.sqrt(np.mean(dist[m] ** 2))) if m.any() else float("nan"))
    return out


WINDOWS = (1, 4, 12, 36, 120)
"""frame windows of the between-factor error table (at the twins' 12 fps: 0.08 s to 10 s)"""


def between_error_growth(R_f: np.ndarray, t_f: np.ndarray, R_t: np.ndarray, t_t: np.ndarray,
                         sigma_t: float, sigma_r_deg: float) -> list[dict]:
    """Per window W: RMS error of the fused relative translation [m] and rotation [deg] over W consecutive
    frames (in the first frame's axes, mean over the three), the between factors' claim sigma sqrt(W), and
    the per-frame sigma of a random walk with the measured growth (error / sqrt(W))."""
    from scipy.spatial.transform import Rotation

    rows = []
    for w in WINDOWS:
        if len(t_f) <= w:
            break
        dt = (np.einsum("nji,nj->ni", R_f[:-w], t_f[w:] - t_f[:-w])
              - np.einsum("nji,nj->ni", R_t[:-w], t_t[w:] - t_t[:-w]))
        rel_f = np.einsum("nji,njk->nik", R_f[:-w], R_f[w:])
        rel_t = np.einsum("nji,njk->nik", R_t[:-w], R_t[w:])
        dr = np.degrees(Rotation.from_matrix(np.einsum("nji,njk->nik", rel_t, rel_f)).as_rotvec())
        et, er = float(np.sqrt(np.mean(dt ** 2))), float(np.sqrt(np.mean(dr ** 2)))
        rows.append({"W [frames]": w, "translation err [m]": et, "claimed [m]": sigma_t * np.sqrt(w),
                     "random-walk sigma [m]": et / np.sqrt(w), "rotation err [deg]": er,
                     "claimed [deg]": sigma_r_deg * np.sqrt(w), "random-walk sigma [deg]": er / np.sqrt(w)})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a synthetic run with artifacts up to triangulate, e.g. calib or demo")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                    help="refine overrides on top of the run's config; repeatable")
    ap.add_argument("--artifacts", type=Path, help="artifact root (default: the project's data/artifacts)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname).1s %(name)s: %(message)s")

    import pyarrow.parquet as pq
    from scipy.spatial.transform import Rotation

    from bench.refine import _table
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas.ground_truth import read_scene, read_truth
    from schemas.reports.georef import GeorefReport
    from bench.run_inputs import refine_lidar_inputs
    from stages.common.poses import Poses
    from stages.refine import RefineConfig, refine
    from stages.refine.evaluate import truth_to_run_enu
    from stages.yieldmap import yield_map

    paths = RunPaths(Path.cwd(), a.run)
    cfg = load_run_config(paths)
    art = (a.artifacts / a.run) if a.artifacts else paths.artifacts
    truth = art / "simulate" / "work" / "truth"
    table = lambda stage, t: pq.read_table(art / stage / f"{t}.parquet")
    geo = GeorefReport.model_validate_json((art / "georef" / "georef.json").read_text())
    true = Poses.from_table(read_truth(truth, "camera_poses"))
    true_c = truth_to_run_enu(true.centre, read_scene(truth), geo.origin)
    fused = Poses.from_table(table("georef", "frame_poses"))

    variants = [("run config", {})] + [(v.split("=", 1)[0], json.loads(v.split("=", 1)[1])) for v in a.variant]
    rows, split_rows = [], []

    def score(label: str, poses: Poses, counts: np.ndarray, extra: dict) -> None:
        """A row of each table for ``poses``; ``counts``: observations per frame id."""
        common, ia, ib = np.intersect1d(poses.frame_id, true.frame_id, return_indices=True)
        s = rotation_split(poses.R_wc[ia], true.R_wc[ib])
        dist = np.linalg.norm(poses.centre[ia] - true_c[ib], axis=1)
        rows.append({"poses": label, "APE t [m]": float(np.sqrt(np.mean(dist ** 2))), "APE R [deg]": s["rmse"],
                     "R constant": s["constant"], "R varying": s["varying"], "R about x": s["x"],
                     "R about y": s["y"], "R about z": s["z"], **extra})
        ang = np.degrees(np.linalg.norm(Rotation.from_matrix(
            np.einsum("nij,nkj->nik", poses.R_wc[ia], true.R_wc[ib])).as_rotvec(), axis=1))
        split = by_observations(ang, dist, counts[common])
        split_rows.append({"poses": label, **{f"obs {k}: frames, R [deg], t [m]": f"{n} {r:.2f} {t:.3f}"
                                             for k, (n, r, t) in split.items()}})

    results = []
    for name, over in variants:
        rc = RefineConfig.model_validate(_merge(cfg.refine.model_dump(), over))
        t0 = time.perf_counter()
        out = refine(table("georef", "frame_poses"), table("ingest", "camera"), table("triangulate", "landmarks_init"),
                     table("triangulate", "observations_init"), truth, config=rc, georef=geo,
                     imu=table("ingest", "imu"), tracks=table("track", "tracks"), **refine_lidar_inputs(art))
        wall = time.perf_counter() - t0
        y = yield_map(out["landmarks_refined"], out["observations_refined"], out["poses_refined"],
                      table("ingest", "camera"), geo, truth=truth, tracks=table("track", "tracks"),
                      config=cfg.yieldmap)
        results.append((name, out, y["yield_summary"].evaluation.identity, wall))

    # the frames' observation counts come from the first refinement's landmarks (all variants share the tracks)
    obs, lm = results[0][1]["observations_refined"], results[0][1]["landmarks_refined"]
    fid = obs.column("frame_id").to_numpy()[np.isin(obs.column("track_id").to_numpy(),
                                                    lm.column("track_id").to_numpy())]
    counts = np.bincount(fid, minlength=int(max(true.frame_id.max(), fused.frame_id.max())) + 1)
    score("fused", fused, counts, {})
    for name, out, ident, wall in results:
        score(f"refined: {name}", Poses.from_table(out["poses_refined"]), counts, {"landmarks": ident.landmarks, "recall": ident.recall, "dup": ident.duplicates_share,
               "same pass": ident.duplicates_same_pass, "other side": ident.duplicates_other_side,
               "spurious": ident.spurious_share, "pos err median [m]": ident.position_error_median_m,
               "cross-side median [m]": ident.cross_side_distance_median_m, "refine [s]": wall})
    print(f"run {a.run}: the detector's tracks ({art}/triangulate); rotation about the camera's x (right: along "
          "the rows), y (down: heading), z (forward: tilt across the row)")
    print(_table(rows, list(rows[-1])))
    print("\nby the frame's observations of refined landmarks")
    print(_table(split_rows, list(split_rows[0])))
    _, ia, ib = np.intersect1d(fused.frame_id, true.frame_id, return_indices=True)
    rc = cfg.refine
    growth = between_error_growth(fused.R_wc[ia], fused.centre[ia], true.R_wc[ib], true_c[ib],
                                  rc.between_translation_sigma_m, rc.between_rotation_sigma_deg)
    print("\nthe fused relative pose over W frames against the true one, and what the run's between sigmas "
          f"claim ({rc.between_translation_sigma_m} m, {rc.between_rotation_sigma_deg} deg per frame)")
    print(_table(growth, list(growth[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
