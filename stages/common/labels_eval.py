"""Scoring a labelled LiDAR map against the synthetic twin's per-return labels (evaluation code only: the
semantic bench and the report's truth comparison, never a stage's computation).

Each map point's true class is its representative return's label in ``lidar_labels`` (SceneClass ground ->
ground, trunk and branch -> wood, leaf -> leaf, fruit -> fruit); per-class IoU ``TP / (TP + FP + FN)`` and their
mean (paper 004 Eq. 15) over all map points, an unlabelled point counting as a miss of its true class.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas.ground_truth import read_truth
from schemas.semantic import ABLATION_STEPS, MapClass

CLASS_NAMES = ("ground", "wood", "leaf", "fruit")
SCENE_TO_MAP = np.array([MapClass.GROUND, MapClass.WOOD, MapClass.WOOD, MapClass.LEAF, MapClass.FRUIT], np.int8)
"""MapClass of each SceneClass (0 ground, 1 trunk, 2 branch, 3 leaf, 4 fruit)"""


def point_truth(points: pa.Table, truth: Path) -> tuple[np.ndarray, np.ndarray]:
    """True MapClass ``(M,)`` and object id ``(M,)`` of every map point, from its representative return."""
    lab = read_truth(truth, "lidar_labels")
    sid = lab.column("scan_id").to_numpy()
    starts = np.searchsorted(sid, np.arange(int(sid.max()) + 2))
    row = starts[points.column("scan_id").to_numpy()] + points.column("point_index").to_numpy()
    cls = lab.column("class_id").to_numpy()[row]
    return SCENE_TO_MAP[cls], lab.column("object_id").to_numpy()[row]


def iou(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """Per-class IoU [%] and ``miou`` over the four classes."""
    out = {}
    for k, name in enumerate(CLASS_NAMES):
        tp = int(((pred == k) & (true == k)).sum())
        union = int(((pred == k) | (true == k)).sum())
        out[name] = 100.0 * tp / union if union else float("nan")
    out["miou"] = float(np.nanmean([out[n] for n in CLASS_NAMES]))
    return out


def ablation(points: pa.Table, true: np.ndarray) -> dict[str, dict[str, float]]:
    """IoU per step of the ablation: ``class_<step>`` columns, and the final ``class_id`` for smoothing."""
    out = {s: iou(points.column(f"class_{s}").to_numpy(), true) for s in ABLATION_STEPS[:-1]}
    out[ABLATION_STEPS[-1]] = iou(points.column("class_id").to_numpy(), true)
    return out


