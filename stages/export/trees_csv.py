"""CSV deliverable ``trees.csv`` for field crews: one line per tree, fruitless trees included.

Columns: ``row`` and ``tree`` (the field numbers: ``rows.row_id`` and the tree's
number along its row, ``tree_id mod 10000``), ``name`` (the layout's label),
``tree_id``, the position in local ENU (``x_m``, ``y_m``), the projected CRS
(``easting_m``, ``northing_m``) and WGS84 (``latitude_deg``,
``longitude_deg``), the apple ``count``, ``mass_kg`` with its interval
(``mass_lo_kg``, ``mass_hi_kg``), ``diameter_mean_mm``, one ``grade_<label>``
column per size grade (apples of the tree in that grade, e.g. ``grade_65-70``),
``trunk_diameter_mm``, ``tcsa_cm2`` and the crop load ``fruit_per_tcsa_cm2``
(empty when unknown). Lines are in field order: by row, then tree. The tree's
label comes from the user's layout file: control characters are dropped and a
label that a spreadsheet would run as a formula (leading ``=``, ``+``, ``-``,
``@``) is quoted with a leading apostrophe.
"""

from __future__ import annotations

import csv
import logging
import re
from pathlib import Path

import numpy as np

from stages.export.base import ExportBundle
from stages.export.sanitise import csv_text

log = logging.getLogger(__name__)

TREE_COLUMNS = ("row", "tree", "name", "tree_id", "x_m", "y_m", "easting_m", "northing_m", "latitude_deg",
                "longitude_deg", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg", "diameter_mean_mm")
LOAD_COLUMNS = ("trunk_diameter_mm", "tcsa_cm2", "fruit_per_tcsa_cm2")
_DECIMALS = {"latitude_deg": 9, "longitude_deg": 9, "x_m": 3, "y_m": 3, "easting_m": 3, "northing_m": 3}
"""fixed decimals: WGS84 degrees to ~0.1 mm, metres to 1 mm; everything else 6 significant digits"""


def _grade_key(label: str) -> tuple[float, int]:
    """Sort key of a grade label: '<a' first, then 'a-b' by a, then '>b'."""
    num = [float(v) for v in re.findall(r"\d+(?:\.\d+)?", label)]
    first = num[0] if num else 0.0
    return (first, 0 if label.startswith("<") else 2 if label.startswith(">") else 1)


def _fmt(v, decimals: int | None = None) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if not np.isfinite(v):
            return ""
        return f"{v:.{decimals}f}" if decimals is not None else f"{v:.6g}"
    return str(v)


def grade_counts(apples, tree_ids: np.ndarray) -> tuple[list[str], np.ndarray]:
    """The grade labels in size order and each tree's apples per grade ``(T, G)``."""
    grade = np.asarray(apples.column("grade").to_pylist(), dtype=object)
    tid = apples.column("tree_id")
    labels = sorted(set(grade.tolist()), key=_grade_key)
    out = np.zeros((len(tree_ids), len(labels)), np.int64)
    ok = ~np.asarray(tid.is_null().to_numpy(zero_copy_only=False))
    t = np.asarray(tid.fill_null(-1).to_numpy())
    order = np.argsort(tree_ids)
    pos = np.searchsorted(tree_ids[order], t[ok])
    pos = np.clip(pos, 0, max(len(tree_ids) - 1, 0))
    found = (tree_ids[order][pos] == t[ok]) if len(tree_ids) else np.zeros(int(ok.sum()), bool)
    lookup = {lab: i for i, lab in enumerate(labels)}
    g = np.array([lookup[v] for v in grade[ok]], np.int64)
    np.add.at(out, (order[pos[found]], g[found]), 1)
    return labels, out


class TreesCsvExporter:
    """``trees.csv``."""

    filename = "trees.csv"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        trees = bundle.trees.sort_by([("row_id", "ascending"), ("tree_id", "ascending")])
        tree_ids = trees.column("tree_id").to_numpy()
        labels, counts = grade_counts(bundle.apples, tree_ids)
        records = trees.to_pylist()
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow([*TREE_COLUMNS, *(f"grade_{g}" for g in labels), *LOAD_COLUMNS])
            for rec, gc in zip(records, counts):
                rec = {**rec, "row": rec["row_id"], "tree": int(rec["tree_id"]) % 10000, "name": csv_text(rec["name"])}
                w.writerow([_fmt(rec.get(c), _DECIMALS.get(c)) for c in TREE_COLUMNS] + [int(v) for v in gc]
                           + [_fmt(rec.get(c)) for c in LOAD_COLUMNS])
        log.info("export: wrote %s (%d trees)", Path(path).name, len(records))
        return Path(path)
