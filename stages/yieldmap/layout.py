"""Reading the block's planting plan (a layout file) into ENU rows and trees, so ids are the grower's.

Vector files (GeoPackage, GeoJSON or any OGR format): a layer of (multi)line
strings gives the rows, one per feature (the parts of a multi-line are joined
in order); a layer of points gives the trees, their rows being the groups of
the row attribute (a line through each group's trees along its principal
direction) or, without that attribute, rows inferred from the tree points like
rows from apples. The layer's CRS must be set.

CSV files (:mod:`stages.yieldmap.layout_csv`), coordinates in
``yieldmap.rows.layout_crs``: either one line per tree (``row``, ``tree``, ``x``,
``y``) or one line per row with its first and last tree (``row``, ``x_first``,
``y_first``, ``x_last``, ``y_last`` and ``spacing_m`` or ``trees``), whose trees
are placed evenly from the first to the last.

Coordinates are converted through WGS84 into the run's ENU frame. A tree's id
is ``row_id * 10000 + tree number``: its label when every tree label of the
row is a whole number, else its position along the row (1-based, from the
row's first tree). An optional trunk-diameter column [mm] feeds the crop load.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from schemas.errors import InputDataError, InputNotFoundError
from stages.common.frames import RunFrames
from stages.yieldmap.layout_csv import CsvColumns, read_layout_csv
from stages.yieldmap.polyline import project
from stages.yieldmap.rows import RowSet, TreeSet, infer_rows

log = logging.getLogger(__name__)


def read_layout(path: Path, frames: RunFrames, *, layer: str | None, row_field: str, tree_field: str,
                expected_spacing_m: float, trunk_field: str = "trunk_diameter_mm", csv: CsvColumns | None = None
                ) -> tuple[RowSet, TreeSet | None]:
    """Rows (and trees, for a point layer or a CSV) of the layout file at ``path``, in ENU metres."""
    import pyogrio
    import shapely

    path = Path(path)
    if not path.exists():
        raise InputNotFoundError(f"layout file {path} does not exist (yieldmap.rows.layout)")
    if path.suffix.lower() == ".csv":
        plan = read_layout_csv(path, csv or CsvColumns(row=row_field, tree=tree_field, trunk=trunk_field))
        xy = _to_enu_xy(frames, plan.lonlat)
        return rows_from_tree_points(xy, plan.rows, plan.trees, plan.trunk_mm, path)
    try:
        df = pyogrio.read_dataframe(path, layer=layer)
    except (pyogrio.errors.DataSourceError, pyogrio.errors.DataLayerError, OSError) as exc:
        raise InputDataError(f"layout file {path}: cannot read layer {layer or '(first)'}: {exc}") from None
    if df.crs is None:
        raise InputDataError(f"layout file {path}: layer {layer or '(first)'} has no CRS; set one (e.g. EPSG:4326)")
    if len(df) == 0:
        raise InputDataError(f"layout file {path}: layer {layer or '(first)'} has no features")
    df = df.to_crs(4326)
    kinds = set(shapely.get_type_id(df.geometry.values).tolist())
    line_kinds, point_kinds = {1, 5}, {0, 4}
    labels = [str(v) for v in df[row_field]] if row_field in df.columns else None
    if kinds <= line_kinds:
        return _rows_from_lines(df, frames, labels), None
    if kinds <= point_kinds:
        return _rows_from_points(df, frames, labels, row_field, tree_field, trunk_field, expected_spacing_m, path)
    raise InputDataError(f"layout file {path}: layer mixes geometry types {sorted(kinds)} (shapely type ids); "
                         "use one layer of row lines or one layer of tree points")


def _to_enu_xy(frames: RunFrames, lonlat: np.ndarray) -> np.ndarray:
    h = np.full(len(lonlat), frames.origin[2])
    return frames.wgs84_to_enu(lonlat[:, 1], lonlat[:, 0], h)[:, :2]


def _ordered_labels(labels: list[str]) -> tuple[list[str], np.ndarray]:
    """Unique labels in natural order (numbers by value) and each input's index into them."""
    def key(s: str):
        digits = "".join(ch for ch in s if ch.isdigit())
        return (0, int(digits), s) if digits else (1, 0, s)
    uniq = sorted(set(labels), key=key)
    pos = {u: i for i, u in enumerate(uniq)}
    return uniq, np.array([pos[s] for s in labels], np.int64)


def _row_ids(names: list[str]) -> np.ndarray:
    """Row ids: the labels themselves when all are whole numbers, else 1..R in order."""
    if all(n.strip().isdigit() for n in names):
        return np.array([int(n) for n in names], np.int32)
    return np.arange(1, len(names) + 1, dtype=np.int32)


def _rows_from_lines(df, frames: RunFrames, labels: list[str] | None) -> RowSet:
    import shapely

    lines = []
    for geom in df.geometry.values:
        parts = shapely.get_parts(geom)
        coords = np.concatenate([shapely.get_coordinates(p) for p in parts])
        lines.append(_to_enu_xy(frames, coords))
    names = labels if labels is not None else [str(i + 1) for i in range(len(lines))]
    uniq, idx = _ordered_labels(names)
    if len(uniq) != len(names):
        raise InputDataError(f"layout rows: row labels are not unique: {sorted(names)}")
    order = np.argsort(idx)
    names = [names[i] for i in order]
    return RowSet(_row_ids(names), names, [lines[i] for i in order], "layout")


def _rows_from_points(df, frames: RunFrames, labels: list[str] | None, row_field: str, tree_field: str,
                      trunk_field: str, spacing: float, path: Path) -> tuple[RowSet, TreeSet]:
    import shapely

    coords = shapely.get_coordinates(shapely.get_parts(df.geometry.values))
    if len(coords) != len(df):
        raise InputDataError(f"layout file {path}: multi-point trees are ambiguous; give one point per tree")
    xy = _to_enu_xy(frames, coords)
    if labels is None:
        rows = infer_rows(xy, expected_spacing_m=spacing, step_deg=0.5, bin_m=0.05, sigma_m=0.25 * spacing,
                          min_row_apples=1)
        if rows.n == 0:
            raise InputDataError(f"layout file {path}: {len(xy)} tree point(s) without a {row_field!r} attribute are "
                                 "too few to find rows; add the attribute")
        rows = RowSet(rows.row_id, rows.names, rows.lines, "layout", rows.info)
        tree_row = project(xy, rows.lines).line
        names = [str(v) for v in df[tree_field]] if tree_field in df.columns else None
        return rows, _trees_on_rows(xy, tree_row, rows, names, _trunk(df, trunk_field, path), path)
    names = [str(v) for v in df[tree_field]] if tree_field in df.columns else None
    return rows_from_tree_points(xy, labels, names, _trunk(df, trunk_field, path), path)


def _trunk(df, trunk_field: str, path: Path) -> np.ndarray | None:
    if trunk_field not in df.columns:
        return None
    try:
        return np.asarray(df[trunk_field], float)
    except (TypeError, ValueError):
        raise InputDataError(f"layout file {path}: column {trunk_field!r} (trunk diameter [mm]) is not numeric"
                             ) from None


def rows_from_tree_points(xy: np.ndarray, labels: list[str], tree_names: list[str] | None,
                          trunk_mm: np.ndarray | None, path: Path) -> tuple[RowSet, TreeSet]:
    """Rows through the trees ``xy (T, 2)`` ENU [m] grouped by row ``labels``: each a line along its trees'
    principal direction, oriented from the tree with the lowest number (or, unnumbered, from its south or west
    end) to the highest."""
    uniq, tree_row = _ordered_labels(labels)
    lines = []
    for r in range(len(uniq)):
        members = np.flatnonzero(tree_row == r)
        p = xy[members]
        c = p.mean(axis=0)
        if len(p) == 1:
            lines.append(np.array([c, c + [1e-3, 0.0]]))
            continue
        _, _, vt = np.linalg.svd(p - c, full_matrices=False)
        d = vt[0] * _orientation(vt[0], p, [tree_names[m] for m in members] if tree_names is not None else None)
        t = (p - c) @ d
        lines.append(np.array([c + t.min() * d, c + t.max() * d]))
    rows = RowSet(_row_ids(uniq), uniq, lines, "layout")
    return rows, _trees_on_rows(xy, tree_row, rows, tree_names, trunk_mm, path)


def _orientation(d: np.ndarray, p: np.ndarray, names: list[str] | None) -> float:
    """+1 or -1: the sign that points ``d`` from the lowest-numbered tree to the highest (else south/west to
    north/east: towards +north for a row within 45 deg of north-south, else towards +east)."""
    if names is not None and all(n.strip().isdigit() for n in names) and len(set(names)) > 1:
        num = np.array([int(n) for n in names])
        t = p @ d
        return 1.0 if t[int(np.argmax(num))] >= t[int(np.argmin(num))] else -1.0
    return 1.0 if (d[1] if abs(d[1]) >= abs(d[0]) else d[0]) >= 0 else -1.0


def _tree_names(labels: list[str] | None, row_labels: list[str], row_ids: list[str], ids: np.ndarray) -> list[str]:
    """A tree's name as a crew reads it on the tags: the layout's tree label when the labels are unique in the
    block ("T1.7"), its row's label and its own when they repeat from row to row ("R2-7"), and without labels
    the row id and number ("2-7")."""
    if labels is None:
        return [f"{r}-{i % 10000}" for r, i in zip(row_ids, ids.tolist(), strict=True)]
    bare = [v.strip() for v in labels]
    if len(set(bare)) == len(bare):
        return bare
    return [f"{r}-{v}" for r, v in zip(row_labels, bare, strict=True)]


def _trees_on_rows(xy: np.ndarray, tree_row: np.ndarray, rows: RowSet, names: list[str] | None,
                   trunk_mm: np.ndarray | None, path: Path) -> TreeSet:
    """Tree ids ``row_id * 10000 + number`` (the label when whole, else the position from the row's start) and
    names ``<row label>-<tree label>``."""
    ids = np.zeros(len(xy), np.int64)
    for r in range(rows.n):
        members = np.flatnonzero(tree_row == r)
        line = rows.lines[r]
        along = (xy[members] - line[0]) @ (line[-1] - line[0])
        order = members[np.argsort(along, kind="stable")]
        labels = [names[m].strip() for m in order] if names is not None else None
        if labels is not None and all(v.isdigit() for v in labels):
            number = np.array([int(v) for v in labels], np.int64)
            if len(set(number.tolist())) != len(number):
                raise InputDataError(f"layout file {path}: row {rows.names[r]!r} numbers two trees alike: "
                                     f"{sorted(number.tolist())}")
        else:
            number = np.arange(1, len(order) + 1, dtype=np.int64)
        ids[order] = int(rows.row_id[r]) * 10000 + number
    tnames = _tree_names(names, [rows.names[r] for r in tree_row], [f"{rows.row_id[r]}" for r in tree_row], ids)
    log.info("layout %s: %d trees on %d rows", path, len(xy), rows.n)
    order = np.lexsort((ids,))
    trunk = None if trunk_mm is None else np.asarray(trunk_mm, float)[order]
    return TreeSet(ids[order], tree_row[order].astype(np.int64), [tnames[i] for i in order], xy[order], "layout",
                   trunk_diameter_mm=trunk)
