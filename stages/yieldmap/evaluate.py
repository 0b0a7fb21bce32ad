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
  radius and mass errors;
- *identity*: each landmark is the true apple whose labelled boxes hold most
  of its observations (:mod:`stages.yieldmap.identity`): recall, duplicates by
  cause, spurious landmarks and the per-apple position error.
- *radius by identity*: each apple found by identity against its first
  landmark: radius and mass errors, split by the apple's largest visible
  fraction, the landmark's size views and its radius source. Unlike the
  nearest-neighbour pairs of *matched apples*, a landmark in a cluster is
  never scored against the neighbouring apple (true radii differ by ~3.5 mm sd).

Truth positions are ENU at the scene's own origin (``scene.json``); they are
moved into the run's ENU frame through WGS84.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from stages.common.frames import RunFrames, parse_origin, reframe
from stages.common.matching import greedy_match
from stages.yieldmap import identity
from stages.yieldmap.harvest import calibrate
from stages.yieldmap.plausibility import robust_cv
from stages.yieldmap.polyline import project

log = logging.getLogger(__name__)


def _pct(pred: float, ref: float) -> float | None:
    return 100.0 * (pred - ref) / ref if ref else None


@dataclass(frozen=True)
class Truth:
    """The twin's apples ``(T,)`` and rows ``(R,)`` in the run's ENU frame."""

    apple_id: np.ndarray
    xyz: np.ndarray
    """``(T, 3)`` apple centres [m, run ENU]"""
    mass_kg: np.ndarray
    radius_mm: np.ndarray
    row: np.ndarray
    """``(T,)`` index of each apple's row into the row arrays"""
    visible: np.ndarray
    """``(T,)`` labelled in at least ``min_visible_frames`` frames"""
    max_visibility: np.ndarray
    """``(T,)`` largest visible fraction of the apple in any frame [1]"""
    row_id: np.ndarray
    fruit_row: np.ndarray
    lines: list[np.ndarray]
    """each row's centre line ``(2, 2)`` [m, run ENU]"""


@dataclass(frozen=True)
class MapApples:
    """The map's apples ``(N,)`` in the run's ENU frame, and its total mass interval."""

    xyz: np.ndarray
    radius_m: np.ndarray
    mass_kg: np.ndarray
    mass_lo_kg: float
    mass_hi_kg: float
    n_size_views: np.ndarray | None = None
    """``(N,)`` size views per apple (for the split of the identity-paired radius error)"""
    radius_source: np.ndarray | None = None
    """``(N,)`` 'measured', 'implausible', 'outlier' or 'imputed'"""


@dataclass(frozen=True)
class MapViews:
    """What the identity evaluation reads besides the positions: the landmark ids ``(N,)`` (the apples'
    order), their observations (schemas.landmarks.OBSERVATIONS) and the refined camera centres per frame id."""

    landmark_id: np.ndarray
    observations: pa.Table
    camera_centre: dict[int, np.ndarray]


def evaluate(truth: Path, frames: RunFrames, apples: MapApples, views: MapViews | None = None, *,
             min_visible_frames: int, match_radius_m: float, trees=None, grades=None, tree_spacing_m: float = 1.0,
             tree_tolerance_m: float = 0.2, corrected_grades: dict[str, float] | None = None,
             identity_min_iou: float = 0.1) -> dict:
    """The evaluation dict (see the module docstring); with ``trees`` (a
    :class:`stages.yieldmap.evaluate_trees.MapTrees`) and ``grades`` also the tree and size-grade comparisons;
    ``identity`` only with ``views`` and MOT truth boxes."""
    from stages.yieldmap.evaluate_trees import evaluate_grades, evaluate_trees

    t = read_truth_in_run_frame(truth, frames, min_visible_frames)
    out = {"min_visible_frames": min_visible_frames, **_totals(t, apples)}
    pred_count, pred_kg = _predicted_per_true_row(t, apples)
    out["rows"], all_count, all_kg = _rows(t, pred_count, pred_kg)
    if int(t.fruit_row.sum()) >= 2:
        out["calibrated_half_rows"] = _calibrated_half_rows(t, all_count, all_kg, pred_count, pred_kg)
    matched = _matched(t, apples, match_radius_m)
    if matched is not None:
        out["matched"] = matched
    from schemas.ground_truth import truth_path

    if trees is not None and truth_path(truth, "trees").is_file():
        out["trees"] = evaluate_trees(truth, frames, trees, spacing_m=tree_spacing_m, tolerance_m=tree_tolerance_m)
    if grades is not None:
        out["grades"] = evaluate_grades(grades, 2000.0 * apples.radius_m, 2.0 * t.radius_mm, t.visible,
                                        corrected_grades)
        out["diameter_robust_cv_truth"] = robust_cv(t.radius_mm[t.visible])
    if views is not None:
        out["identity"], lab = _identity(truth, t, apples, views, identity_min_iou)
        out["radius_by_identity"] = identity.radius_errors(lab, apples, t)
    log.info("truth: %d landmarks vs %d visible (>= %d frames) apples (%s %%), %d on the trees",
             len(apples.xyz), int(t.visible.sum()), min_visible_frames, out["visible"]["count_error_pct"],
             len(t.mass_kg))
    return out


def read_truth_in_run_frame(truth: Path, frames: RunFrames, min_visible_frames: int) -> Truth:
    """The truth folder's apples and rows, moved from the scene's ENU origin into the run's through WGS84."""
    from schemas.ground_truth import read_scene, read_truth

    scene_origin = parse_origin(read_scene(truth)["origin"], "scene.json")
    t_apples = read_truth(truth, "apples")
    t_rows = read_truth(truth, "rows")

    def to_run(table, cols) -> np.ndarray:
        return reframe(np.stack([table.column(c).to_numpy() for c in cols], 1), scene_origin, frames.origin)

    row_id = t_rows.column("row_id").to_numpy()
    starts = to_run(t_rows, [f"start_{a}_m" for a in "xyz"])[:, :2]
    ends = to_run(t_rows, [f"end_{a}_m" for a in "xyz"])[:, :2]
    idx = {int(r): i for i, r in enumerate(row_id)}
    return Truth(apple_id=t_apples.column("apple_id").to_numpy(), xyz=to_run(t_apples, ("x_m", "y_m", "z_m")), mass_kg=t_apples.column("mass_kg").to_numpy(),
                 radius_mm=t_apples.column("radius_mm").to_numpy(),
                 row=np.array([idx[int(r)] for r in t_apples.column("row_id").to_numpy()], np.int64),
                 visible=t_apples.column("n_frames_visible").to_numpy() >= min_visible_frames,
                max_visibility=t_apples.column("max_visibility").to_numpy().astype(np.float64), row_id=row_id,
                 fruit_row=t_rows.column("fruit_row").to_numpy(zero_copy_only=False),
                 lines=[np.array([s, e]) for s, e in zip(starts, ends)])


def _totals(t: Truth, apples: MapApples) -> dict:
    """Count and mass against the visible apples and against every apple on the trees."""
    n_pred, m_pred = len(apples.xyz), float(np.sum(apples.mass_kg))
    vis_kg = float(t.mass_kg[t.visible].sum())
    return {
        "visible": {"truth_count": int(t.visible.sum()), "truth_mass_kg": vis_kg,
                    "count_error_pct": _pct(n_pred, int(t.visible.sum())), "mass_error_pct": _pct(m_pred, vis_kg),
                    "truth_mass_in_interval": bool(apples.mass_lo_kg <= vis_kg <= apples.mass_hi_kg)},
        "all_apples": {"truth_count": len(t.mass_kg), "truth_mass_kg": float(t.mass_kg.sum()),
                       "count_error_pct": _pct(n_pred, len(t.mass_kg)),
                       "mass_error_pct": _pct(m_pred, t.mass_kg.sum())},
        "predicted": {"count": n_pred, "mass_kg": m_pred},
    }


def _predicted_per_true_row(t: Truth, apples: MapApples) -> tuple[np.ndarray, np.ndarray]:
    """Predicted apples and kilograms ``(R,)`` per true row: each apple goes to the nearest true centre line."""
    n_rows = len(t.lines)
    if not len(apples.xyz):
        return np.zeros(n_rows, np.int64), np.zeros(n_rows)
    pred_row = project(apples.xyz[:, :2], t.lines).line
    return (np.bincount(pred_row, minlength=n_rows),
            np.bincount(pred_row, weights=apples.mass_kg, minlength=n_rows))


def _rows(t: Truth, pred_count: np.ndarray, pred_kg: np.ndarray) -> tuple[list[dict], np.ndarray, np.ndarray]:
    """The per-row table, and every row's true count and kilograms ``(R,)`` (all apples on its trees)."""
    n_rows = len(t.lines)
    all_count = np.bincount(t.row, minlength=n_rows)
    all_kg = np.bincount(t.row, weights=t.mass_kg, minlength=n_rows)
    vis_count = np.bincount(t.row[t.visible], minlength=n_rows)
    vis_kg = np.bincount(t.row[t.visible], weights=t.mass_kg[t.visible], minlength=n_rows)
    rows = [{"row": int(t.row_id[i]), "fruit_row": bool(t.fruit_row[i]), "predicted": int(pred_count[i]),
             "predicted_kg": float(pred_kg[i]), "truth_visible": int(vis_count[i]),
             "truth_visible_kg": float(vis_kg[i]), "truth_all": int(all_count[i]), "truth_all_kg": float(all_kg[i])}
            for i in range(n_rows)]
    return rows, all_count, all_kg


def _calibrated_half_rows(t: Truth, all_count: np.ndarray, all_kg: np.ndarray, pred_count: np.ndarray,
                          pred_kg: np.ndarray) -> dict:
    """The true harvest of every other fruit row calibrates the predicted count and mass of the rest."""
    fruit_idx = np.flatnonzero(t.fruit_row)
    names = [str(int(r)) for r in t.row_id]
    half = fruit_idx[::2]
    rest = np.setdiff1d(fruit_idx, half)
    cal = {}
    for key, gt_all, pred in (("count", all_count.astype(float), pred_count.astype(float)),
                              ("mass_kg", all_kg, pred_kg)):
        # unit groups index the fruit rows, whose predictions the calibration scales
        c = calibrate(np.searchsorted(fruit_idx, half), gt_all[half], pred[half], pred[fruit_idx],
                      [names[i] for i in fruit_idx])
        if c["scale"] is not None:
            est, ref = c["scale"] * pred[rest].sum(), gt_all[rest].sum()
            c["unharvested_truth"] = float(ref)
            c["unharvested_error_pct"] = _pct(float(est), float(ref))
        cal[key] = c
    return cal


def _matched(t: Truth, apples: MapApples, match_radius_m: float) -> dict | None:
    """Position, radius and mass errors of the landmarks matched one to one to true apples (None: no pair)."""
    ip, jt = greedy_match(apples.xyz, t.xyz, match_radius_m)
    if not len(ip):
        return None
    pos = np.linalg.norm(apples.xyz[ip] - t.xyz[jt], axis=1)
    dr = apples.radius_m[ip] * 1000.0 - t.radius_mm[jt]
    dm = (apples.mass_kg[ip] - t.mass_kg[jt]) * 1000.0
    return {
        "radius_m": match_radius_m, "pairs": len(ip), "unmatched_predicted": int(len(apples.xyz) - len(ip)),
        "position_error_median_m": float(np.median(pos)), "position_error_p90_m": float(np.percentile(pos, 90)),
        "radius_bias_mm": float(np.mean(dr)), "radius_mae_mm": float(np.mean(np.abs(dr))),
        "mass_bias_g": float(np.mean(dm)), "mass_mae_g": float(np.mean(np.abs(dm))),
        "matched_truth_visible_share": float(t.visible[jt].mean()),
    }


def _identity(truth: Path, t: Truth, apples: MapApples, views: MapViews,
              min_iou: float) -> tuple[dict, identity.Labelled]:
    """Recall, duplicates by cause, spurious landmarks and per-apple position error by box identity; and the
    labelled landmarks."""
    boxes = identity.read_visible_boxes(truth, t.apple_id)
    lab = identity.label_landmarks(boxes, views.observations, views.landmark_id, views.camera_centre, t.row,
                                   t.lines, min_iou)
    out = identity.summarise(lab, apples.xyz, t.xyz, t.visible, min_iou)
    pct = lambda v: float("nan") if v is None else 100.0 * v
    log.info("truth by identity: recall %.1f %% (%d of %d visible apples); %d landmarks: %d duplicates (%.1f %%: "
             "%d same pass, %d other side), %d spurious (%.1f %%); position error median %.3f m, p90 %.3f m; "
             "cross-side distance median %.3f m over %d apples",
             pct(out["recall"]), out["apples_found"], out["visible_apples"], out["landmarks"], out["duplicates"],
             pct(out["duplicates_share"]), out["duplicates_same_pass"], out["duplicates_other_side"],
             out["spurious"], pct(out["spurious_share"]), out["position_error_median_m"] or float("nan"),
             out["position_error_p90_m"] or float("nan"), out["cross_side_distance_median_m"] or float("nan"),
             out["cross_side_apples"])
    return out, lab
