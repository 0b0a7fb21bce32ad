"""Evaluation of the semantic map against the synthetic twin's truth (evaluation code: never called by the stage).

- *labels*: each map point's true class is its representative return's label in ``lidar_labels``
  (SceneClass ground -> ground, trunk and branch -> wood, leaf -> leaf, fruit -> fruit); per-class IoU
  ``TP / (TP + FP + FN)`` and their mean (paper Eq. 15) over all map points, an unlabelled point counting as a
  miss of its true class; the same for every ablation column;
- *clusters*: fruit clusters against the twin's apples that the LiDAR map holds (at least one fruit return in
  the map), one-to-one within ``match_radius_m``; count error per row and for the block (paper Eq. 17);
- *canopy*: each LiDAR tree matched to the nearest true trunk within 0.5 m; height error against the tree's
  true height, width error against its row's canopy thickness.

- *completion*: the ablation's extra row, the grid's labels (``class_grid``) completed as the stage does before
  its smoothing, so that the completion's share and the smoothing's share of the final labels are told apart;
- *observed*: the same IoU over the points the camera could label (ground, and the non-ground points seen in at
  least one frame), which tells the fusion's accuracy apart from the map's coverage.

Truth positions are ENU at the scene's own origin; they are moved into the run's ENU frame through WGS84.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas.ground_truth import SceneClass, read_scene, read_truth
from schemas.semantic import MapClass
from stages.common.frames import Origin, parse_origin, reframe
from stages.common.labels_eval import ablation, iou, point_truth
from stages.common.matching import greedy_match
from stages.semantic.config import CompletionConfig


def truth_to_run(xyz: np.ndarray, truth: Path, run_origin: Origin) -> np.ndarray:
    """Truth ENU points ``(N, 3)`` in the run's ENU frame."""
    return reframe(xyz, parse_origin(read_scene(truth)["origin"], "scene.json"), run_origin)


@dataclass(frozen=True)
class ClusterScore:
    """Cluster count against the apples the map holds: per row and block, and the one-to-one matching."""

    per_row: dict[int, tuple[int, int]]
    """true row id -> (clusters, apples in the map)"""
    block: tuple[int, int]
    matched: int
    precision: float
    recall: float


def cluster_score(clusters: pa.Table, points: pa.Table, obj: np.ndarray, true_cls: np.ndarray, truth: Path,
                  run_origin: Origin, match_radius_m: float = 0.05) -> ClusterScore:
    """Clusters against the twin's apples that have at least one fruit return among the map's points."""
    apples = read_truth(truth, "apples")
    in_map = np.unique(obj[true_cls == MapClass.FRUIT])
    aid = apples.column("apple_id").to_numpy()
    keep = np.isin(aid, in_map)
    axyz = truth_to_run(np.stack([apples.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)[keep], truth,
                        run_origin)
    arow = apples.column("row_id").to_numpy()[keep]
    cxyz = np.stack([clusters.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    # clusters go to the row of their nearest mapped apple, so the table does not depend on LiDAR rows
    from scipy.spatial import cKDTree

    crow = arow[cKDTree(axyz).query(cxyz)[1]] if len(axyz) and len(cxyz) else np.zeros(len(cxyz), int)
    per_row = {int(r): (int((crow == r).sum()), int((arow == r).sum())) for r in np.unique(arow)}
    ia, _ = greedy_match(cxyz, axyz, match_radius_m)
    return ClusterScore(per_row, (len(cxyz), len(axyz)), len(ia), len(ia) / max(len(cxyz), 1),
                        len(ia) / max(len(axyz), 1))


def completed_labels(points: pa.Table, config: CompletionConfig, step: str = "grid") -> np.ndarray:
    """MapClass ``(M,)`` of every map point after the ablation's ``step`` (column ``class_<step>``) and the
    completion; ``grid`` gives the stage's labels before its KNN smoothing."""
    from stages.semantic.canopy import find_trees, trunk_distance
    from stages.semantic.completion import complete
    from stages.semantic.stage import heights_above_ground

    cls = points.column(f"class_{step}").to_numpy().copy()
    xyz = np.stack([points.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    ground = csf_ground(points)
    if config.enabled:
        h = heights_above_ground(xyz[ground], xyz[~ground])
        # the trunks' positions do not depend on the row direction (it only numbers the rows)
        trunk_m = trunk_distance(xyz[~ground, :2], find_trees(xyz[~ground], h, np.array([1.0, 0.0])))
        cls[~ground] = complete(cls[~ground], h, config, trunk_m)
    return cls


def observed_iou(points: pa.Table, true: np.ndarray) -> dict[str, float]:
    """Per-class IoU [%] of the final labels over the ground and the non-ground points seen in a frame."""
    cls = points.column("class_id").to_numpy()
    seen = csf_ground(points) | (points.column("n_observations").to_numpy() > 0)
    return iou(cls[seen], true[seen])


def csf_ground(points: pa.Table) -> np.ndarray:
    """The map points ``(M,) bool`` the cloth filter called ground (the fusion's input; the final ``class_id``
    also holds the completion's ground band): the ablation columns hold ground there and fused labels (-1 to 3,
    never ground) elsewhere."""
    return points.column("class_projection").to_numpy() == MapClass.GROUND


def count_error_pct(pred: int, true: int) -> float:
    """Paper Eq. 17: ``|N_p - N_t| / N_t`` [%]."""
    return 100.0 * abs(pred - true) / true if true else float("nan")


def canopy_score(canopy: pa.Table, truth: Path, run_origin: Origin) -> dict[str, float]:
    """Height and width errors [cm] of the LiDAR trees matched to true trunks within 0.5 m."""
    trees = read_truth(truth, "trees")
    rows = read_truth(truth, "rows")
    txyz = truth_to_run(np.stack([trees.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), truth, run_origin)
    cxyz = np.stack([canopy.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    ic, it = greedy_match(cxyz[:, :2], txyz[:, :2], 0.5)
    thick = dict(zip(rows.column("row_id").to_pylist(), rows.column("thickness_m").to_pylist()))
    th = np.array([thick[r] for r in trees.column("row_id").to_numpy()[it]])
    dh = (canopy.column("height_m").to_numpy()[ic] - trees.column("height_m").to_numpy()[it]) * 100
    dw = (canopy.column("width_m").to_numpy()[ic] - th) * 100
    ok_h, ok_w = np.isfinite(dh), np.isfinite(dw)
    return {"trees_found": len(cxyz), "trees_true": len(txyz), "matched": len(ic),
            "height_mae_cm": float(np.mean(np.abs(dh[ok_h]))) if ok_h.any() else float("nan"),
            "height_bias_cm": float(np.mean(dh[ok_h])) if ok_h.any() else float("nan"),
            "width_mae_cm": float(np.mean(np.abs(dw[ok_w]))) if ok_w.any() else float("nan"),
            "width_bias_cm": float(np.mean(dw[ok_w])) if ok_w.any() else float("nan")}


def ground_score(points: pa.Table, true: np.ndarray, is_plane: np.ndarray) -> dict[str, float]:
    """Ground IoU [%] of CSF (before the completion's ground band) and of the plane baseline mask, against the
    truth."""
    csf = csf_ground(points)
    g = true == MapClass.GROUND
    f = lambda m: 100.0 * (m & g).sum() / max((m | g).sum(), 1)
    return {"csf_iou": float(f(csf)), "plane_iou": float(f(is_plane)),
            "csf_precision": float(100.0 * (csf & g).sum() / max(csf.sum(), 1)),
            "csf_recall": float(100.0 * (csf & g).sum() / max(g.sum(), 1))}


__all__ = ["SceneClass", "ablation", "canopy_score", "cluster_score", "completed_labels", "count_error_pct", "csf_ground",
           "ground_score", "iou", "observed_iou", "point_truth", "truth_to_run"]
