"""The report's semantic section: a top view of the labelled LiDAR map, the LiDAR fruit clusters beside the
camera landmarks per row, and (for the twin) the ablation table of the label IoU against its truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas.reports.yield_summary import YieldSummary
from schemas.semantic import ABLATION_STEPS
from stages.report import figures
from stages.report.markup import table

COLOURS = {0: "#96704a", 1: "#783c14", 2: "#28aa28", 3: "#e6141e", -1: "#a0a0a0"}
NAMES = {0: "ground", 1: "wood", 2: "leaf", 3: "fruit", -1: "unlabelled"}
STEP_LABELS = {"projection": "projection only", "depth_check": "+ depth check", "box_3d": "+ 3D box constraint",
               "grid": "+ multi-scale grid",
               "smoothing": "+ completion, KNN smoothing, LiDAR intensity bands (each when on)"}


def top_view(points: pa.Table, dpi: int, max_points: int) -> str:
    """Scatter of the map seen from above, coloured by class (ground drawn first, fruit last)."""
    fig, ax = figures._figure(7.5, 5.0)
    cls = points.column("class_id").to_numpy()
    x, y = points.column("x_m").to_numpy(), points.column("y_m").to_numpy()
    rng = np.random.default_rng(0)
    for k in (0, -1, 1, 2, 3):
        i = np.flatnonzero(cls == k)
        if len(i) > max_points:
            i = rng.choice(i, max_points, replace=False)
        ax.scatter(x[i], y[i], s=0.3 if k != 3 else 1.5, c=COLOURS[k], label=NAMES[k], linewidths=0)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(markerscale=8, loc="upper right", fontsize=8)
    return figures._encode(fig, dpi)


def crosscheck_table(s: YieldSummary) -> str:
    c = s.lidar_crosscheck
    if c is None:
        return "<p>No LiDAR fruit clusters.</p>"
    body = [(r.row, r.landmarks, r.lidar_clusters, r.lidar_clusters - r.landmarks) for r in c.per_row]
    return table(("row", "camera landmarks", "LiDAR clusters", "difference"), body,
                 total=("all rows", c.landmarks, c.clusters - c.clusters_outside_rows,
                        c.clusters - c.clusters_outside_rows - c.landmarks))


def ablation_table(points: pa.Table, truth: Path | None) -> str:
    if truth is None:
        return ""
    from stages.common.labels_eval import ablation, point_truth

    true, _ = point_truth(points, Path(truth))
    res = ablation(points, true)
    body = [(STEP_LABELS[s], *(f"{res[s][k]:.1f}" for k in ("ground", "wood", "leaf", "fruit", "miou")))
            for s in ABLATION_STEPS]
    return ("<p>Label IoU [%] of the map's points against the twin's per-return labels; a point left unlabelled "
            "counts as a miss of its class. (Paper 004's 74.33 % mIoU is its 2D segmenter's pixel score on its "
            "image test set, Table 1, not a score of the 3D map.)</p>" + table(("fusion", "ground", "wood", "leaf", "fruit", "mIoU"), body))


def section(points: pa.Table | None, s: YieldSummary, truth: Path | None, dpi: int, max_points: int) -> str:
    """The section's HTML (empty when the run has no semantic map)."""
    if points is None:
        return ""
    return ("<section><h2>Semantic LiDAR map</h2>"
            f'<img src="{top_view(points, dpi, max_points)}" alt="labelled LiDAR map, top view">'
            "<p>LiDAR fruit clusters beside the camera's landmarks per row (independent counts: a difference is a "
            "diagnostic, not averaged into the yield):</p>" + crosscheck_table(s) + ablation_table(points, truth)
            + "</section>")
