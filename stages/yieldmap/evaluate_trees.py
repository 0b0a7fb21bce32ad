"""Trees, size grades and crop load of the map against the twin's truth (evaluation only, synthetic runs).

*Trees*: the map's trees are matched one to one to the true trunk bases
(closest pairs first, within half the tree spacing, so a match is the tree
of that planting slot). Reported: map trees, true trees on the fruit rows, the
matched pairs and how many carry the truth's row and tree number
(``row_id * 10000 + index_in_row + 1``), the offsets of the fruit rows' true
trees to their nearest map tree (median, p90, max, and how many are within
``tolerance_m``), the map trees matching no true tree (phantoms) and the
fruit-row trees matching no map tree (missing).

*Grades*: the map's apples per size grade against the truth's visible
apples (labelled in ``min_visible_frames`` frames, the reference of the count)
and all apples on the trees, graded by the true diameter.

*Crop load*: for matched trees with a TCSA, the map's apples per cm^2 against
the true apples of that tree per the same TCSA (so it measures the per-tree
count, the TCSA being an input).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.common.frames import RunFrames, parse_origin, reframe
from stages.common.matching import greedy_match
from stages.yieldmap.grades import Grades


@dataclass(frozen=True)
class MapTrees:
    """The map's trees: ENU ``xy (T, 2)`` [m], ids ``row_id * 10000 + number``, apple counts, TCSA [cm^2] (NaN)."""

    xy: np.ndarray
    tree_id: np.ndarray
    count: np.ndarray
    tcsa_cm2: np.ndarray


def _pct(pred: float, ref: float) -> float | None:
    return 100.0 * (pred - ref) / ref if ref else None


def _q(v: np.ndarray, q: float) -> float | None:
    return float(np.percentile(v, q)) if len(v) else None


def evaluate_trees(truth: Path, frames: RunFrames, trees: MapTrees, *, spacing_m: float,
                   tolerance_m: float) -> dict:
    """The tree comparison dict (see the module docstring)."""
    from schemas.ground_truth import read_scene, read_truth

    origin = parse_origin(read_scene(truth)["origin"], "scene.json")
    t = read_truth(truth, "trees")
    rows = read_truth(truth, "rows")
    fruit_rows = set(np.asarray(rows.column("row_id").to_numpy())[rows.column("fruit_row").to_numpy(
        zero_copy_only=False)].tolist())
    txy = reframe(np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), origin, frames.origin)[:, :2]
    t_row = t.column("row_id").to_numpy()
    t_id = t_row.astype(np.int64) * 10000 + t.column("index_in_row").to_numpy() + 1
    t_count = t.column("n_apples").to_numpy()
    on_fruit = np.isin(t_row, list(fruit_rows))
    im, jt = greedy_match(trees.xy, txy, 0.5 * spacing_m)
    fxy = txy[on_fruit]
    if len(trees.xy):
        d = np.min(np.linalg.norm(fxy[:, None, :] - trees.xy[None, :, :], axis=-1), axis=1)
    else:
        d = np.full(len(fxy), np.inf)
    same = trees.tree_id[im] == t_id[jt]
    load = _crop_load(trees, t_count, im, jt)
    return {
        "map_trees": int(len(trees.xy)), "truth_trees": int(len(txy)), "truth_fruit_row_trees": int(on_fruit.sum()),
        "matched": int(len(im)), "matched_same_id": int(same.sum()),
        "matched_fruit_row": int(on_fruit[jt].sum()), "matched_fruit_row_same_id": int((same & on_fruit[jt]).sum()),
        "phantom": int(len(trees.xy) - len(im)), "missing_fruit_row": int(on_fruit.sum() - on_fruit[jt].sum()),
        "tolerance_m": tolerance_m, "fruit_row_within_tolerance": int((d <= tolerance_m).sum()),
        "offset_median_m": _q(d, 50), "offset_p90_m": _q(d, 90), "offset_max_m": float(d.max()) if len(d) else None,
        "crop_load": load,
    }


def _crop_load(trees: MapTrees, t_count: np.ndarray, im: np.ndarray, jt: np.ndarray) -> dict | None:
    tcsa = trees.tcsa_cm2[im]
    ok = np.isfinite(tcsa) & (tcsa > 0)
    if not ok.any():
        return None
    pred = trees.count[im][ok] / tcsa[ok]
    ref = t_count[jt][ok] / tcsa[ok]
    err = pred - ref
    return {"trees": int(ok.sum()), "truth_mean_per_cm2": float(ref.mean()), "predicted_mean_per_cm2": float(pred.mean()),
            "bias_per_cm2": float(err.mean()), "mae_per_cm2": float(np.abs(err).mean())}


def evaluate_grades(grades: Grades, diameter_mm: np.ndarray, truth_diameter_mm: np.ndarray,
                    truth_visible: np.ndarray, corrected: dict[str, float] | None = None) -> list[dict]:
    """Per grade: predicted apples (and the noise-corrected expectation, when given) against the visible and
    all true apples in that grade (true diameter)."""
    k = len(grades.labels)
    pred = np.bincount(grades.index(diameter_mm), minlength=k)
    vis = np.bincount(grades.index(truth_diameter_mm[truth_visible]), minlength=k)
    allc = np.bincount(grades.index(truth_diameter_mm), minlength=k)
    return [{"grade": g, "predicted": int(pred[i]), "truth_visible": int(vis[i]), "truth_all": int(allc[i]),
             "count_error_pct": _pct(float(pred[i]), float(vis[i])),
             "share_predicted": float(pred[i] / max(pred.sum(), 1)), "share_truth": float(vis[i] / max(vis.sum(), 1)),
             "noise_corrected": None if corrected is None else corrected[g],
             "noise_corrected_error_pct": None if corrected is None else _pct(corrected[g], float(vis[i]))}
            for i, g in enumerate(grades.labels)]
