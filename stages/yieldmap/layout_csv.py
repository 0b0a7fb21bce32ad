"""A planting plan as CSV: one line per tree, or one line per row with its first and last tree and the spacing.

Tree form: columns ``row``, ``tree``, ``x``, ``y`` (names configurable) and an
optional trunk diameter [mm]. Row form: ``row``, ``x_first``, ``y_first``,
``x_last``, ``y_last`` and either ``spacing_m`` (trees every that many metres
from the first tree, the last one included when within a tenth of a spacing)
or ``trees`` (that many trees evenly from the first to the last); trees are
numbered 1.. from the first. ``x``/``y`` are in the configured CRS (longitude
and latitude for EPSG:4326). Rows and trees without fruit are part of the plan
like any other, so they appear in the map with zero.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import InputDataError


@dataclass(frozen=True)
class CsvColumns:
    """Column names of a CSV layout and the CRS of its coordinates."""

    row: str = "row"
    tree: str = "tree"
    x: str = "x"
    y: str = "y"
    spacing: str = "spacing_m"
    count: str = "trees"
    trunk: str = "trunk_diameter_mm"
    crs: str = "EPSG:4326"


@dataclass(frozen=True)
class TreePlan:
    """Trees of a CSV plan: row labels, tree labels, WGS84 ``lonlat (T, 2)`` [deg], trunk diameters [mm] or None."""

    rows: list[str]
    trees: list[str]
    lonlat: np.ndarray
    trunk_mm: np.ndarray | None


def read_layout_csv(path: Path, cols: CsvColumns) -> TreePlan:
    """The trees of the CSV plan at ``path`` (tree form or row form, told apart by the columns)."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        records = list(csv.DictReader(fh))
    header = set(records[0]) if records else set()
    if not records:
        raise InputDataError(f"layout file {path}: no lines below the header")
    if cols.row not in header:
        raise InputDataError(f"layout file {path}: no {cols.row!r} column (yieldmap.rows.row_field); "
                             f"columns: {sorted(header)}")
    if {cols.x, cols.y} <= header:
        return _tree_form(path, records, cols, header)
    ends = {f"{cols.x}_first", f"{cols.y}_first", f"{cols.x}_last", f"{cols.y}_last"}
    if ends <= header:
        return _row_form(path, records, cols, header)
    raise InputDataError(f"layout file {path}: needs columns {cols.x!r}, {cols.y!r} (one line per tree) or "
                         f"{sorted(ends)} (one line per row); columns: {sorted(header)}")


def _number(path: Path, line: int, record: dict, column: str) -> float:
    try:
        return float(record[column])
    except (TypeError, ValueError):
        raise InputDataError(f"layout file {path}: line {line}: column {column!r} = {record[column]!r} is not a "
                             "number") from None


def _trunk(path: Path, records: list[dict], cols: CsvColumns, header: set) -> np.ndarray | None:
    if cols.trunk not in header:
        return None
    return np.array([_number(path, i + 2, r, cols.trunk) if (r[cols.trunk] or "").strip() else np.nan
                     for i, r in enumerate(records)])


def _to_lonlat(path: Path, x: np.ndarray, y: np.ndarray, crs: str) -> np.ndarray:
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        src = CRS.from_user_input(crs)
    except CRSError:
        raise InputDataError(f"layout file {path}: yieldmap.rows.layout_crs {crs!r} is not a CRS") from None
    lon, lat = Transformer.from_crs(src, 4326, always_xy=True).transform(x, y)
    lonlat = np.column_stack([lon, lat])
    if not np.isfinite(lonlat).all() or (np.abs(lonlat[:, 1]) > 90).any():
        raise InputDataError(f"layout file {path}: coordinates are not valid in {crs} (lat/lon out of range)")
    return lonlat


def _tree_form(path: Path, records: list[dict], cols: CsvColumns, header: set) -> TreePlan:
    x = np.array([_number(path, i + 2, r, cols.x) for i, r in enumerate(records)])
    y = np.array([_number(path, i + 2, r, cols.y) for i, r in enumerate(records)])
    trees = [str(r[cols.tree]) for r in records] if cols.tree in header else None
    rows = [str(r[cols.row]).strip() for r in records]
    if trees is None:  # numbered in file order within each row
        seen: dict[str, int] = {}
        trees = []
        for row in rows:
            seen[row] = seen.get(row, 0) + 1
            trees.append(str(seen[row]))
    return TreePlan(rows, trees, _to_lonlat(path, x, y, cols.crs), _trunk(path, records, cols, header))


def _row_form(path: Path, records: list[dict], cols: CsvColumns, header: set) -> TreePlan:
    rows, trees, xs, ys, trunks = [], [], [], [], []
    trunk = _trunk(path, records, cols, header)
    for i, r in enumerate(records):
        line = i + 2
        p0 = np.array([_number(path, line, r, f"{cols.x}_first"), _number(path, line, r, f"{cols.y}_first")])
        p1 = np.array([_number(path, line, r, f"{cols.x}_last"), _number(path, line, r, f"{cols.y}_last")])
        k = _tree_count(path, line, r, cols, header, p0, p1)
        t = np.linspace(0.0, 1.0, k) if k > 1 else np.zeros(1)
        pts = p0 + t[:, None] * (p1 - p0)
        rows += [str(r[cols.row]).strip()] * k
        trees += [str(j + 1) for j in range(k)]
        xs.append(pts[:, 0])
        ys.append(pts[:, 1])
        trunks.append(np.full(k, np.nan if trunk is None else trunk[i]))
    return TreePlan(rows, trees, _to_lonlat(path, np.concatenate(xs), np.concatenate(ys), cols.crs),
                    None if trunk is None else np.concatenate(trunks))


def _tree_count(path: Path, line: int, record: dict, cols: CsvColumns, header: set, p0: np.ndarray,
                p1: np.ndarray) -> int:
    """Trees of a row line: the ``trees`` column, or the row length over the spacing (metres: a projected CRS)."""
    if cols.count in header and (record[cols.count] or "").strip():
        k = int(_number(path, line, record, cols.count))
    elif cols.spacing in header and (record[cols.spacing] or "").strip():
        spacing = _number(path, line, record, cols.spacing)
        if spacing <= 0:
            raise InputDataError(f"layout file {path}: line {line}: {cols.spacing} = {spacing} m must be positive")
        length = _length_m(p0, p1, cols.crs)
        k = int(np.floor(length / spacing + 0.1)) + 1
    else:
        raise InputDataError(f"layout file {path}: line {line}: give {cols.spacing!r} [m] or {cols.count!r}")
    if k < 1:
        raise InputDataError(f"layout file {path}: line {line}: a row needs at least one tree, got {k}")
    return k


def _length_m(p0: np.ndarray, p1: np.ndarray, crs: str) -> float:
    """Distance [m] between two points of ``crs`` (geodesic for geographic CRSs)."""
    from pyproj import CRS, Geod

    c = CRS.from_user_input(crs)
    if c.is_geographic:
        _, _, d = Geod(ellps="WGS84").inv(p0[0], p0[1], p1[0], p1[1])
        return float(d)
    return float(np.linalg.norm(p1 - p0))
