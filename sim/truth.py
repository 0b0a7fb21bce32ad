"""Writing the truth folder: Parquet tables (schemas.ground_truth), MOTChallenge files, harvest CSV, JSON.

Large per-frame tables (boxes, LiDAR labels) are streamed chunk by chunk;
the static tables (apples, trees, rows, branches) are written at the end when
the apples' visibility counts are known.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from schemas import ground_truth as gt
from schemas.table import TableSchema
from schemas.types import matrix_to_quat
from sim.orchard import Orchard
from sim.tree import KIND_NAMES
from sim.visibility import FrameBoxes

COMPRESSION = "zstd"
"""Parquet compression of the truth tables"""


def write_table(folder: Path, name: str, columns: dict) -> None:
    """Validate ``columns`` against truth table ``name``'s schema and write it."""
    entry = gt.TRUTH_FILES[name]
    table = entry.schema.table(columns, where=f"truth {name}")
    path = folder / entry.filename
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression=COMPRESSION)


class TableStream:
    """A truth table written in chunks (one row group each)."""

    def __init__(self, folder: Path, name: str):
        entry = gt.TRUTH_FILES[name]
        self.schema: TableSchema = entry.schema
        self.name = name
        self.path = folder / entry.filename
        self._writer = pq.ParquetWriter(self.path, self.schema.arrow(), compression=COMPRESSION)

    def write(self, columns: dict) -> None:
        table = self.schema.table(columns, where=f"truth {self.name}")
        if table.num_rows:
            self._writer.write_table(table)

    def close(self) -> None:
        self._writer.close()


class BoxStream:
    """Per-frame boxes: every box to ``boxes.parquet``, labelled ones to MOTChallenge ``gt.txt`` too."""

    def __init__(self, folder: Path, apple_ids: np.ndarray | None = None):
        """``apple_ids``: truth id of each apple index (None: the index itself)."""
        self.table = TableStream(folder, "boxes")
        self._ids = apple_ids
        mot = gt.truth_path(folder, "mot_gt")
        mot.parent.mkdir(parents=True, exist_ok=True)
        self._mot = open(mot, "w", newline="\n")

    def write(self, frames: list[tuple[int, FrameBoxes]]) -> None:
        """Append the boxes of consecutive ``(frame_id, boxes)`` (one row group per call)."""
        if not frames:
            return
        fid = np.concatenate([np.full(len(b.apple), f, np.int64) for f, b in frames])
        cat = {k: np.concatenate([getattr(b, k) for _, b in frames]) for k in
               ("apple", "vis_box", "full_box", "uv", "depth", "visible_px", "total_px", "visibility", "labelled")}
        if self._ids is not None:
            cat["apple"] = self._ids[cat["apple"]]
        vb, fb = cat["vis_box"], cat["full_box"]
        self.table.write({
            "frame_id": fid, "apple_id": cat["apple"],
            "x1_px": vb[:, 0], "y1_px": vb[:, 1], "x2_px": vb[:, 2], "y2_px": vb[:, 3],
            "full_x1_px": fb[:, 0], "full_y1_px": fb[:, 1], "full_x2_px": fb[:, 2], "full_y2_px": fb[:, 3],
            "u_px": cat["uv"][:, 0], "v_px": cat["uv"][:, 1], "depth_m": cat["depth"],
            "visible_px": cat["visible_px"], "total_px": cat["total_px"], "visibility": cat["visibility"],
            "labelled": cat["labelled"]})
        lab = np.flatnonzero(cat["labelled"])
        x1, y1, x2, y2 = (vb[lab, k].astype(float) for k in range(4))
        vis = cat["visibility"][lab].astype(float)
        self._mot.writelines(
            f"{f + 1},{a + 1},{l:.2f},{t:.2f},{r - l:.2f},{b - t:.2f},1,1,{v:.4f}\n"
            for f, a, l, t, r, b, v in zip(fid[lab].tolist(), cat["apple"][lab].tolist(), x1.tolist(), y1.tolist(),
                                          x2.tolist(), y2.tolist(), vis.tolist()))

    def close(self) -> None:
        self.table.close()
        self._mot.close()


def write_seqinfo(folder: Path, name: str, fps: float, n_frames: int, width: int, height: int) -> None:
    """MOTChallenge ``seqinfo.ini`` of the sequence."""
    text = (f"[Sequence]\nname={name}\nimDir=img1\nframeRate={fps:g}\nseqLength={n_frames}\nimWidth={width}\n"
            f"imHeight={height}\nimExt=.jpg\n")
    gt.truth_path(folder, "mot_seqinfo").write_text(text)


def write_json(folder: Path, name: str, obj: dict) -> None:
    gt.truth_path(folder, name).write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def write_static(folder: Path, o: Orchard, n_visible: np.ndarray, n_any: np.ndarray, max_vis: np.ndarray) -> None:
    """Apples, trees, rows, branches and the per-row harvest CSV."""
    a, t, rows, b = o.apples, o.trees, o.rows, o.branches
    row_id = rows.row_id
    write_table(folder, "apples", {
        "apple_id": a.ids, "row_id": row_id[a.row_index], "tree_id": a.tree, "cluster_id": a.cluster,
        "x_m": a.centre[:, 0], "y_m": a.centre[:, 1], "z_m": a.centre[:, 2], "radius_mm": 1000.0 * a.radius,
        "mass_kg": a.mass, "density_kg_m3": a.density, "depth_in_canopy_m": a.depth_m,
        "n_frames_visible": n_visible, "n_frames_any_pixel": n_any, "max_visibility": max_vis,
        "visible_ever": n_visible > 0})
    per_tree = np.bincount(a.tree, minlength=t.n)
    kg_tree = np.bincount(a.tree, weights=a.mass, minlength=t.n)
    write_table(folder, "trees", {
        "tree_id": np.arange(t.n), "row_id": row_id[t.row_index], "index_in_row": t.index_in_row,
        "x_m": t.base[:, 0], "y_m": t.base[:, 1], "z_m": t.base[:, 2], "height_m": t.height_m,
        "load_factor": t.load_factor, "fruitless": t.fruitless, "n_apples": per_tree, "mass_kg": kg_tree})
    per_row = np.bincount(a.row_index, minlength=rows.n)
    kg_row = np.bincount(a.row_index, weights=a.mass, minlength=rows.n)
    first = np.array([np.flatnonzero((t.row_index == r) & (t.index_in_row == 0))[0] for r in range(rows.n)])
    last = np.array([np.flatnonzero(t.row_index == r)[np.argmax(t.index_in_row[t.row_index == r])]
                     for r in range(rows.n)])
    p = rows.params
    write_table(folder, "rows", {
        "row_id": row_id, "cultivar": list(rows.cultivar), "fruit_row": rows.fruit,
        "start_x_m": t.base[first, 0], "start_y_m": t.base[first, 1], "start_z_m": t.base[first, 2],
        "end_x_m": t.base[last, 0], "end_y_m": t.base[last, 1], "end_z_m": t.base[last, 2],
        "azimuth_deg": np.full(rows.n, o.frame.azimuth_deg), "thickness_m": 2 * rows.half_thickness_m,
        "canopy_bottom_m": np.full(rows.n, p.canopy_bottom_m), "canopy_top_m": np.full(rows.n, p.canopy_top_m),
        "leaf_density_factor": rows.leaf_factor, "n_trees": np.bincount(t.row_index, minlength=rows.n),
        "n_apples": per_row, "mass_kg": kg_row})
    write_table(folder, "branches", {
        "branch_id": np.arange(len(b.tree)), "tree_id": b.tree, "kind": [KIND_NAMES[k] for k in b.kind],
        "start_x_m": b.p0[:, 0], "start_y_m": b.p0[:, 1], "start_z_m": b.p0[:, 2],
        "end_x_m": b.p1[:, 0], "end_y_m": b.p1[:, 1], "end_z_m": b.p1[:, 2],
        "radius_start_m": b.r0, "radius_end_m": b.r1})
    with open(gt.truth_path(folder, "harvest"), "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(gt.HARVEST_COLUMNS)
        for r in range(rows.n):
            w.writerow([int(row_id[r]), rows.cultivar[r], int((t.row_index == r).sum()), int(per_row[r]),
                        f"{kg_row[r]:.1f}"])


def pose_columns(T: np.ndarray) -> dict:
    """``x_m .. qw`` columns of poses ``T (N, 4, 4)``."""
    q = matrix_to_quat(T[:, :3, :3]) if len(T) else np.zeros((0, 4))
    p = T[:, :3, 3]
    return {"x_m": p[:, 0], "y_m": p[:, 1], "z_m": p[:, 2], "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2],
            "qw": q[:, 3]}


__all__ = ["BoxStream", "TableStream", "pose_columns", "write_json", "write_seqinfo", "write_static", "write_table"]
