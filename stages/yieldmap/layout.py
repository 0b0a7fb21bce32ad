"""Reading a row/tree layout file (GeoPackage, GeoJSON or any OGR vector format) into ENU rows and trees.

A layer of (multi)line strings gives the rows, one per feature (the parts of a
multi-line are joined in order). A layer of points gives the trees; their rows
are the groups of the row attribute (a line through each group's trees along
its principal direction) or, without that attribute, rows inferred from the
tree points like rows from apples. The layer's CRS must be set; coordinates
are converted through WGS84 into the run's ENU frame.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from schemas.errors import InputDataError, InputNotFoundError
from stages.common.frames import RunFrames
from stages.yieldmap.polyline import project
from stages.yieldmap.rows import RowSet, TreeSet, infer_rows

log = logging.getLogger(__name__)


def read_layout(path: Path, frames: RunFrames, *, layer: str | None, row_field: str, tree_field: str,
                expected_spacing_m: float) -> tuple[RowSet, TreeSet | None]:
    """Rows (and trees, for a point layer) of the layout file at ``path``, in ENU metres."""
    import pyogrio
    import shapely

    path = Path(path)
    if not path.exists():
        raise InputNotFoundError(f"layout file {path} does not exist (yieldmap.rows.layout)")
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
        return _rows_from_points(df, frames, labels, row_field, tree_field, expected_spacing_m, path)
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
                      spacing: float, path: Path) -> tuple[RowSet, TreeSet]:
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
    else:
        uniq, tree_row = _ordered_labels(labels)
        lines = []
        for r in range(len(uniq)):
            p = xy[tree_row == r]
            c = p.mean(axis=0)
            if len(p) == 1:
                lines.append(np.array([c, c + [1e-3, 0.0]]))
                continue
            _, _, vt = np.linalg.svd(p - c, full_matrices=False)
            t = (p - c) @ vt[0]
            lines.append(np.array([c + t.min() * vt[0], c + t.max() * vt[0]]))
        rows = RowSet(_row_ids(uniq), uniq, lines, "layout")
    names = [str(v) for v in df[tree_field]] if tree_field in df.columns else None
    ids, tnames = np.zeros(len(xy), np.int64), []
    for r in range(rows.n):
        members = np.flatnonzero(tree_row == r)
        line = rows.lines[r]
        dirv = line[-1] - line[0]
        along = (xy[members] - line[0]) @ dirv
        for j, m in enumerate(members[np.argsort(along)]):
            ids[m] = int(rows.row_id[r]) * 10000 + j + 1
    for i in range(len(xy)):
        tnames.append(names[i] if names is not None else f"{rows.row_id[tree_row[i]]}-{ids[i] % 10000}")
    log.info("layout %s: %d trees on %d rows", path, len(xy), rows.n)
    return rows, TreeSet(ids, tree_row.astype(np.int64), tnames, xy, "layout")
