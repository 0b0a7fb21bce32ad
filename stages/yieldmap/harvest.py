"""Comparison with a harvest file (paper Table A1) and a harvest-calibrated estimate.

Table A1: per harvested row (or tree), ground truth ``GT``, predicted ``P``,
``|P - GT|`` and ``100 |P - GT| / GT``; the total row compares the sums
(``|sum P - sum GT|``, not the sum of the errors), as in the paper.

Calibration: the ratio estimator ``s = sum GT / sum P`` over the harvested
units scales the prediction of every row (``calibrated = s P``); the block
estimate is the harvested truth plus ``s P`` of the rows without harvest. Its
error is estimated by leave-one-row-out: for every harvested row ``j``,
``s_-j`` is fitted on the other rows and ``s_-j P_j`` compared with ``GT_j``.
Per-tree harvests are compared per tree and calibrated per row (a row's
trees are left out together).
"""

from __future__ import annotations

import csv
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import InputDataError, InputNotFoundError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class HarvestRecord:
    """Harvest units: label of the row (and tree), and the harvested count and/or mass [kg] (NaN: not given)."""

    row_label: list[str]
    tree_label: list[str] | None
    count: np.ndarray
    mass_kg: np.ndarray
    path: str


def read_harvest(path: Path, *, row_column: str, tree_column: str | None, count_column: str | None,
                 mass_column: str | None) -> HarvestRecord:
    """Parse the harvest CSV; errors name the file, line, column and value."""
    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"harvest file {path} does not exist (yieldmap.harvest.path)")
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        need = [row_column] + ([tree_column] if tree_column else [])
        for c in need:
            if c not in cols:
                raise InputDataError(f"harvest file {path}: no column {c!r} (columns: {cols})")
        have_count = bool(count_column) and count_column in cols
        have_mass = bool(mass_column) and mass_column in cols
        if not (have_count or have_mass):
            raise InputDataError(f"harvest file {path}: neither count column {count_column!r} nor mass column "
                                 f"{mass_column!r} is present (columns: {cols})")
        rows, trees, counts, masses = [], [], [], []
        for line, rec in enumerate(reader, start=2):
            rows.append(str(rec[row_column]).strip())
            if tree_column:
                trees.append(str(rec[tree_column]).strip())
            counts.append(_number(rec, count_column, have_count, path, line, "apples"))
            masses.append(_number(rec, mass_column, have_mass, path, line, "kg"))
    if not rows:
        raise InputDataError(f"harvest file {path}: no data rows")
    keys = list(zip(rows, trees)) if tree_column else rows
    if len(set(keys)) != len(keys):
        raise InputDataError(f"harvest file {path}: a {'tree' if tree_column else 'row'} appears twice")
    return HarvestRecord(rows, trees if tree_column else None, np.array(counts), np.array(masses), str(path))


def _number(rec: dict, col: str | None, present: bool, path: Path, line: int, unit: str) -> float:
    if not present or col is None:
        return float("nan")
    raw = (rec.get(col) or "").strip()
    if raw == "":
        return float("nan")
    try:
        v = float(raw)
    except ValueError:
        raise InputDataError(f"harvest file {path}, line {line}: column {col!r} value {raw!r} is not a number "
                             f"[{unit}]") from None
    if not np.isfinite(v) or v < 0:
        raise InputDataError(f"harvest file {path}, line {line}: column {col!r} value {raw!r} must be a finite "
                             f"number >= 0 [{unit}]")
    return v


def match_labels(labels: list[str], names: list[str], ids: np.ndarray, what: str, path: str) -> np.ndarray:
    """Index of every harvest label among ``names`` (exact), else among ``ids`` (the label's digits as a number).

    A label that matches nothing gets -1: the map has no such row (a row without fruit is not inferred), so its
    prediction is 0; it is logged and listed in the comparison as unmatched.
    """
    by_name = {n: i for i, n in enumerate(names)}
    by_id = {int(v): i for i, v in enumerate(ids)}
    out = np.empty(len(labels), np.int64)
    for k, lab in enumerate(labels):
        if lab in by_name:
            out[k] = by_name[lab]
            continue
        digits = "".join(ch for ch in lab if ch.isdigit())
        if digits and int(digits) in by_id:
            out[k] = by_id[int(digits)]
            continue
        out[k] = -1
        log.warning("harvest file %s: %s %r matches no %s of the map (known: %s); its prediction is 0",
                    path, what, lab, what, ", ".join(names[:20]))
    return out


def table_a1(labels: list[str], gt: np.ndarray, predicted: np.ndarray) -> dict:
    """Table A1 rows and total for the units with a ground truth value."""
    ok = np.isfinite(gt)
    rows = []
    for lab, g, p in zip(np.asarray(labels, object)[ok], gt[ok], predicted[ok]):
        err = abs(p - g)
        rows.append({"unit": lab, "gt": float(g), "predicted": float(p), "abs_error": float(err),
                     "pct_error": float(100.0 * err / g) if g > 0 else None})
    g_tot, p_tot = float(gt[ok].sum()), float(predicted[ok].sum())
    err = abs(p_tot - g_tot)
    return {"rows": rows, "total": {"gt": g_tot, "predicted": p_tot, "abs_error": err,
                                    "pct_error": 100.0 * err / g_tot if g_tot > 0 else None}}


def calibrate(unit_group: np.ndarray, gt: np.ndarray, predicted: np.ndarray, group_predicted: np.ndarray,
              group_names: list[str]) -> dict:
    """Ratio calibration on harvested units and its leave-one-group(row)-out error.

    ``unit_group`` is each harvest unit's row index, ``gt``/``predicted`` per
    unit, ``group_predicted`` the prediction of every row of the map.
    """
    ok = np.isfinite(gt)
    g, p, grp = gt[ok], predicted[ok], unit_group[ok]
    out: dict = {"scale": None, "harvested_rows": sorted({group_names[i] for i in grp}), "loo": [],
                 "loo_mean_abs_pct_error": None, "loo_rmse": None}
    if p.sum() <= 0:
        return out
    s = float(g.sum() / p.sum())
    out["scale"] = s
    harvested = np.zeros(len(group_predicted), bool)
    harvested[grp] = True
    others = group_predicted[~harvested]
    out["unharvested_predicted"] = float(others.sum())
    out["unharvested_calibrated"] = float(s * others.sum())
    out["block_calibrated"] = float(g.sum() + s * others.sum())
    out["block_scaled"] = float(s * group_predicted.sum())
    errs, pct = [], []
    for r in np.unique(grp):
        rest = grp != r
        if p[rest].sum() <= 0:
            continue
        s_r = float(g[rest].sum() / p[rest].sum())
        est, truth = s_r * float(p[~rest].sum()), float(g[~rest].sum())
        errs.append(est - truth)
        pct.append(100.0 * abs(est - truth) / truth if truth > 0 else np.nan)
        out["loo"].append({"row": group_names[r], "scale": s_r, "estimate": est, "gt": truth, "error": est - truth,
                           "pct_error": pct[-1] if np.isfinite(pct[-1]) else None})
    if errs:
        out["loo_rmse"] = float(np.sqrt(np.mean(np.square(errs))))
        fin = np.array(pct)[np.isfinite(pct)]
        out["loo_mean_abs_pct_error"] = float(fin.mean()) if len(fin) else None
    return out


@dataclass(frozen=True)
class RowHarvest:
    """Per-row columns for the rows table (NaN where not available) and the JSON comparison."""

    harvest_count: np.ndarray
    harvest_kg: np.ndarray
    calibrated_count: np.ndarray
    calibrated_kg: np.ndarray
    report: dict


def compare(record: HarvestRecord, row_names: list[str], row_ids: np.ndarray, row_count: np.ndarray,
            row_kg: np.ndarray, tree_names: list[str] | None = None, tree_ids: np.ndarray | None = None,
            tree_row: np.ndarray | None = None, tree_count: np.ndarray | None = None,
            tree_kg: np.ndarray | None = None) -> RowHarvest:
    """Table A1 and calibration of the map's rows (or trees) against ``record``."""
    n_rows = len(row_names)
    per_tree = record.tree_label is not None
    if per_tree:
        if tree_names is None or tree_ids is None or tree_row is None or tree_count is None or tree_kg is None:
            raise InputDataError(f"harvest file {record.path}: per-tree harvest but the map has no trees")
        unit = match_labels(record.tree_label, tree_names, tree_ids, "tree", record.path)
        raw = record.tree_label
        group = np.where(unit >= 0, tree_row[np.maximum(unit, 0)], -1)
        pred_count = np.where(unit >= 0, tree_count[np.maximum(unit, 0)], 0).astype(float)
        pred_kg = np.where(unit >= 0, tree_kg[np.maximum(unit, 0)], 0.0)
    else:
        unit = match_labels(record.row_label, row_names, row_ids, "row", record.path)
        raw = record.row_label
        group = unit
        pred_count = np.where(unit >= 0, row_count[np.maximum(unit, 0)], 0).astype(float)
        pred_kg = np.where(unit >= 0, row_kg[np.maximum(unit, 0)], 0.0)
    names = tree_names if per_tree else row_names
    labels = [names[i] if i >= 0 else raw[k] for k, i in enumerate(unit)]
    matched = unit[unit >= 0]
    if len(np.unique(matched)) != len(matched):
        raise InputDataError(f"harvest file {record.path}: two lines match the same {'tree' if per_tree else 'row'}")
    # unmatched lines form extra calibration groups of their own (after the map's rows)
    extra = np.flatnonzero(group < 0)
    group = group.copy()
    group[extra] = len(row_names) + np.arange(len(extra))
    group_names = list(row_names) + [raw[k] for k in extra]
    report: dict = {"file": record.path, "unit": "tree" if per_tree else "row",
                    "unmatched": [raw[k] for k in extra]}
    h_count, h_kg = np.full(n_rows, np.nan), np.full(n_rows, np.nan)
    c_count, c_kg = np.full(n_rows, np.nan), np.full(n_rows, np.nan)
    for key, gt, pred, row_pred, h_out, c_out in (
            ("count", record.count, pred_count, row_count.astype(float), h_count, c_count),
            ("mass_kg", record.mass_kg, pred_kg, row_kg, h_kg, c_kg)):
        if not np.isfinite(gt).any():
            continue
        cal = calibrate(group, gt, pred, np.concatenate([row_pred, np.zeros(len(extra))]), group_names)
        report[key] = {"table_a1": table_a1(labels, gt, pred), "calibration": cal}
        ok = np.isfinite(gt) & (group < n_rows)
        sums = np.bincount(group[ok], weights=gt[ok], minlength=n_rows)
        has = np.bincount(group[ok], minlength=n_rows) > 0
        h_out[has] = sums[has]
        if cal["scale"] is not None:
            c_out[:] = cal["scale"] * row_pred
    log.info("harvest: compared %d %ss from %s", len(unit), report["unit"], record.path)
    return RowHarvest(h_count, h_kg, c_count, c_kg, report)
