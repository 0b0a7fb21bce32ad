"""Evaluation of the yield map against the synthetic twin's ground truth (``schemas.ground_truth``).

References (issue 6, acceptance 2):

- *visible*: true apples labelled in at least ``min_visible_frames`` frames, the
  apples the pipeline can be expected to reconstruct; the landmark count and
  the total mass are compared with their count and true mass;
- *harvest view*: every apple on the trees, visible or not;
- *per row*: predicted apples are given to the nearest true row centre line,
  so the table does not depend on how rows were inferred;
- *calibrated*: the true per-row harvest of every other fruit row (half the
  rows) calibrates the predicted per-row counts and masses of the others
  (:func:`stages.yieldmap.harvest.calibrate`, leave-one-row-out error);
- *matched apples*: each landmark is matched to its nearest true apple within
  ``match_radius_m``, one to one (closest pairs first), for the position,
  radius and mass errors.

Truth positions are ENU at the scene's own origin (``scene.json``); they are
moved into the run's ENU frame through WGS84.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from stages.common.frames import RunFrames, parse_origin, reframe
from stages.common.matching import greedy_match
from stages.yieldmap.harvest import calibrate
from stages.yieldmap.polyline import project

log = logging.getLogger(__name__)


def _pct(pred: float, ref: float) -> float | None:
    return 100.0 * (pred - ref) / ref if ref else None


def evaluate(truth: Path, frames: RunFrames, apple_xyz: np.ndarray, apple_radius_m: np.ndarray,
             apple_mass_kg: np.ndarray, mass_lo_kg: float, mass_hi_kg: float, *, min_visible_frames: int,
             match_radius_m: float) -> dict:
    """The evaluation dict (see the module docstring); ``apple_*`` are the map's apples in run ENU."""
    from schemas.ground_truth import read_scene, read_truth

    scene = read_scene(truth)
    t_apples = read_truth(truth, "apples")
    t_rows = read_truth(truth, "rows")
    scene_origin = parse_origin(scene["origin"], "scene.json")

    def to_run(xyz: np.ndarray) -> np.ndarray:
        return reframe(xyz, scene_origin, frames.origin)

    txyz = to_run(np.stack([t_apples.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1))
    t_mass = t_apples.column("mass_kg").to_numpy()
    t_radius = t_apples.column("radius_m").to_numpy()
    t_row = t_apples.column("row_id").to_numpy()
    visible = t_apples.column("n_frames_visible").to_numpy() >= min_visible_frames
    n_pred, m_pred = int(len(apple_xyz)), float(np.sum(apple_mass_kg))
    out: dict = {
        "min_visible_frames": min_visible_frames,
        "visible": {"truth_count": int(visible.sum()), "truth_mass_kg": float(t_mass[visible].sum()),
                    "count_error_pct": _pct(n_pred, int(visible.sum())),
                    "mass_error_pct": _pct(m_pred, float(t_mass[visible].sum())),
                    "truth_mass_in_interval": bool(mass_lo_kg <= t_mass[visible].sum() <= mass_hi_kg)},
        "all_apples": {"truth_count": int(len(t_mass)), "truth_mass_kg": float(t_mass.sum()),
                       "count_error_pct": _pct(n_pred, len(t_mass)), "mass_error_pct": _pct(m_pred, t_mass.sum())},
        "predicted": {"count": n_pred, "mass_kg": m_pred},
    }

    # per true row: predicted apples go to the nearest true centre line
    row_ids = t_rows.column("row_id").to_numpy()
    starts = to_run(np.stack([t_rows.column(f"start_{a}_m").to_numpy() for a in "xyz"], 1))[:, :2]
    ends = to_run(np.stack([t_rows.column(f"end_{a}_m").to_numpy() for a in "xyz"], 1))[:, :2]
    lines = [np.array([s, e]) for s, e in zip(starts, ends)]
    pred_row = project(apple_xyz[:, :2], lines).line if n_pred else np.zeros(0, np.int64)
    pred_count = np.bincount(pred_row, minlength=len(lines)) if n_pred else np.zeros(len(lines), np.int64)
    pred_kg = np.bincount(pred_row, weights=apple_mass_kg, minlength=len(lines)) if n_pred else np.zeros(len(lines))
    idx = {int(r): i for i, r in enumerate(row_ids)}
    t_row_idx = np.array([idx[int(r)] for r in t_row], np.int64)
    all_count = np.bincount(t_row_idx, minlength=len(lines))
    all_kg = np.bincount(t_row_idx, weights=t_mass, minlength=len(lines))
    vis_count = np.bincount(t_row_idx[visible], minlength=len(lines))
    vis_kg = np.bincount(t_row_idx[visible], weights=t_mass[visible], minlength=len(lines))
    fruit = t_rows.column("fruit_row").to_numpy(zero_copy_only=False)
    out["rows"] = [{"row": int(row_ids[i]), "fruit_row": bool(fruit[i]), "predicted": int(pred_count[i]),
                    "predicted_kg": float(pred_kg[i]), "truth_visible": int(vis_count[i]),
                    "truth_visible_kg": float(vis_kg[i]), "truth_all": int(all_count[i]),
                    "truth_all_kg": float(all_kg[i])} for i in range(len(lines))]

    # harvest of every other fruit row calibrates the rest
    fruit_idx = np.flatnonzero(fruit)
    names = [str(int(r)) for r in row_ids]
    if len(fruit_idx) >= 2:
        half = fruit_idx[::2]
        cal = {}
        for key, gt_all, pred in (("count", all_count.astype(float), pred_count.astype(float)),
                                  ("mass_kg", all_kg, pred_kg)):
            # unit groups index the fruit rows, whose predictions the calibration scales
            c = calibrate(np.searchsorted(fruit_idx, half), gt_all[half], pred[half], pred[fruit_idx],
                          [names[i] for i in fruit_idx])
            rest = np.setdiff1d(fruit_idx, half)
            if c["scale"] is not None:
                est, ref = c["scale"] * pred[rest].sum(), gt_all[rest].sum()
                c["unharvested_truth"] = float(ref)
                c["unharvested_error_pct"] = _pct(float(est), float(ref))
            cal[key] = c
        out["calibrated_half_rows"] = cal

    ip, jt = greedy_match(apple_xyz, txyz, match_radius_m)
    if len(ip):
        pos = np.linalg.norm(apple_xyz[ip] - txyz[jt], axis=1)
        dr = (apple_radius_m[ip] - t_radius[jt]) * 1000.0
        dm = (apple_mass_kg[ip] - t_mass[jt]) * 1000.0
        out["matched"] = {
            "radius_m": match_radius_m, "pairs": int(len(ip)), "unmatched_predicted": int(n_pred - len(ip)),
            "position_error_median_m": float(np.median(pos)), "position_error_p90_m": float(np.percentile(pos, 90)),
            "radius_bias_mm": float(np.mean(dr)), "radius_mae_mm": float(np.mean(np.abs(dr))),
            "mass_bias_g": float(np.mean(dm)), "mass_mae_g": float(np.mean(np.abs(dm))),
            "matched_truth_visible_share": float(visible[jt].mean()),
        }
    log.info("truth: %d landmarks vs %d visible (>= %d frames) apples (%s %%), %d on the trees",
             n_pred, int(visible.sum()), min_visible_frames, out["visible"]["count_error_pct"], len(t_mass))
    return out
