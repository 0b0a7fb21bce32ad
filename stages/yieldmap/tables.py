"""Arrow tables of the yield stage (schemas in :mod:`schemas.yieldmap`) from the computed arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas import yieldmap as ys
from stages.common.frames import RunFrames
from stages.yieldmap.grades import Grades
from stages.yieldmap.grid import Grid
from stages.yieldmap.harvest import RowHarvest
from stages.yieldmap.rows import RowSet, TreeSet
from stages.yieldmap.sizing import ApplesSizing
from stages.yieldmap.uncertainty import Interval


def _nullable(values: np.ndarray, valid: np.ndarray, type_: pa.DataType) -> pa.Array:
    return pa.array(np.where(valid, values, 0), type=type_, mask=~np.asarray(valid, bool))


@dataclass(frozen=True)
class AppleColumns:
    """Everything one row of the apples table is built from, for ``N`` landmarks in ``track_id`` order."""

    ids: np.ndarray
    """``(N,)`` landmark track ids (the apple ids)"""
    xyz: np.ndarray
    """``(N, 3)`` ENU [m]"""
    en: np.ndarray
    """``(N, 2)`` easting, northing [m] in the projected CRS"""
    wgs: np.ndarray
    """``(N, 3)`` latitude [deg], longitude [deg], ellipsoidal height [m]"""
    sizing: ApplesSizing
    per_apple: Interval
    """per-apple mass [kg] with interval"""
    landmarks: pa.Table
    """landmarks_refined sorted by track_id (n_obs, reproj_after_px)"""
    apple_row: np.ndarray
    """``(N,)`` row index into ``rows`` (-1: none)"""
    apple_tree: np.ndarray
    """``(N,)`` tree index into ``trees`` (-1: none)"""
    rows: RowSet
    trees: TreeSet
    grid: Grid
    grades: Grades

    @property
    def diameter_mm(self) -> np.ndarray:
        return 2000.0 * self.sizing.radius_m


def apples_table(a: AppleColumns) -> pa.Table:
    """One row per landmark, in ``track_id`` order."""
    from stages.yieldmap.size import masked_median

    sz, views, iv, n = a.sizing, a.sizing.views, a.per_apple, len(a.ids)
    depth = masked_median(views.depth_m, views.valid) if n else np.zeros(0)
    row_id = a.rows.row_id[np.maximum(a.apple_row, 0)] if a.rows.n else np.zeros(n, np.int32)
    tree_id = a.trees.tree_id[np.maximum(a.apple_tree, 0)] if a.trees.n else np.zeros(n, np.int64)
    return ys.APPLES.table({
        "apple_id": a.ids, "x_m": a.xyz[:, 0], "y_m": a.xyz[:, 1], "z_m": a.xyz[:, 2],
        "easting_m": a.en[:, 0], "northing_m": a.en[:, 1],
        "latitude_deg": a.wgs[:, 0], "longitude_deg": a.wgs[:, 1], "altitude_m": a.wgs[:, 2],
        "radius_mm": sz.radius_m * 1000.0, "radius_sd_mm": sz.radius_sd_m * 1000.0,
        "diameter_mm": a.diameter_mm, "grade": a.grades.label(a.diameter_mm),
        "radius_source": np.asarray(sz.source).tolist(),
        "size_z": pa.array(sz.size_z, mask=~np.isfinite(sz.size_z)),
        "n_size_views": sz.n_views.astype(np.int32), "depth_m": pa.array(depth, mask=~np.isfinite(depth)),
        "depth_sd_m": pa.array(sz.depth_sd_m, mask=~np.isfinite(sz.depth_sd_m)),
        "volume_cm3": sz.volume_m3 * 1e6, "mass_g": iv.mass_kg * 1000.0, "mass_lo_g": iv.lo_kg * 1000.0,
        "mass_hi_g": iv.hi_kg * 1000.0,
        "n_obs": a.landmarks.column("n_obs"), "reproj_px": a.landmarks.column("reproj_after_px"),
        "row_id": _nullable(row_id, a.apple_row >= 0, pa.int32()),
        "tree_id": _nullable(tree_id, a.apple_tree >= 0, pa.int64()),
        "cell_id": a.grid.cell_id[a.grid.apple_cell] if n else np.zeros(0, np.int64),
    }, where="yield apples")


def grid_table(grid: Grid, frames: RunFrames, count: np.ndarray, iv: Interval, zone: list[str | None]) -> pa.Table:
    """Every grid cell with its totals and yield zone."""
    d = grid.size_m
    e0, n0 = grid.ix * d, grid.iy * d
    ll = frames.projected_to_wgs84(e0 + 0.5 * d, n0 + 0.5 * d)
    area = d * d
    return ys.GRID.table({
        "cell_id": grid.cell_id, "ix": grid.ix, "iy": grid.iy, "easting_min_m": e0.astype(float),
        "northing_min_m": n0.astype(float), "size_m": np.full(grid.n, d),
        "latitude_deg": ll[:, 0], "longitude_deg": ll[:, 1],
        "count": count, "mass_kg": iv.mass_kg, "mass_lo_kg": iv.lo_kg, "mass_hi_kg": iv.hi_kg,
        "apples_per_m2": count / area, "kg_per_m2": iv.mass_kg / area, "zone": pa.array(zone, pa.string()),
    }, where="yield grid")


def rows_table(rows: RowSet, frames: RunFrames, count: np.ndarray, iv: Interval,
               harvest: RowHarvest | None) -> pa.Table:
    """Every row with its line (ENU ends, projected WKB), totals and harvest columns."""
    import shapely

    starts = np.array([ln[0] for ln in rows.lines]).reshape(-1, 2)
    ends = np.array([ln[-1] for ln in rows.lines]).reshape(-1, 2)
    wkb = []
    for ln in rows.lines:
        en = frames.enu_to_projected(np.column_stack([ln, np.zeros(len(ln))]))
        wkb.append(shapely.to_wkb(shapely.linestrings(en)))
    length = rows.lengths_m
    az = np.degrees(np.arctan2(ends[:, 0] - starts[:, 0], ends[:, 1] - starts[:, 1])) % 360.0
    nan = np.full(rows.n, np.nan)
    h = harvest or RowHarvest(nan, nan, nan, nan, {})
    return ys.ROWS.table({
        "row_id": rows.row_id, "name": list(rows.names), "source": [rows.source] * rows.n,
        "x0_m": starts[:, 0], "y0_m": starts[:, 1], "x1_m": ends[:, 0], "y1_m": ends[:, 1],
        "length_m": length, "azimuth_deg": az, "geometry_wkb": wkb,
        "count": count, "mass_kg": iv.mass_kg, "mass_lo_kg": iv.lo_kg, "mass_hi_kg": iv.hi_kg,
        "kg_per_m": np.where(length > 0, iv.mass_kg / np.where(length > 0, length, 1.0), np.nan),
        "harvest_count": _nullable(np.nan_to_num(h.harvest_count).astype(np.int64), np.isfinite(h.harvest_count),
                                   pa.int64()),
        "harvest_kg": _nullable(np.nan_to_num(h.harvest_kg), np.isfinite(h.harvest_kg), pa.float64()),
        "calibrated_count": _nullable(np.nan_to_num(h.calibrated_count), np.isfinite(h.calibrated_count),
                                      pa.float64()),
        "calibrated_kg": _nullable(np.nan_to_num(h.calibrated_kg), np.isfinite(h.calibrated_kg), pa.float64()),
    }, where="yield rows")


def _maybe(values: np.ndarray) -> pa.Array:
    values = np.asarray(values, float)
    return pa.array(np.nan_to_num(values), pa.float64(), mask=~np.isfinite(values))


def trees_table(trees: TreeSet, rows: RowSet, frames: RunFrames, count: np.ndarray, iv: Interval,
                diameter_mean_mm: np.ndarray, trunk: np.ndarray) -> pa.Table:
    """Every tree with its position in the three frames, totals, mean fruit diameter and crop load (from the
    trunk diameters ``trunk (T,)`` [mm], NaN where unknown)."""
    from stages.yieldmap.cropload import crop_load, tcsa_cm2

    tcsa = tcsa_cm2(trunk)
    xyz = np.column_stack([trees.xy, np.zeros(trees.n)])
    wgs = frames.enu_to_wgs84(xyz)
    en = frames.wgs84_to_projected(wgs[:, 0], wgs[:, 1])
    return ys.TREES.table({
        "tree_id": trees.tree_id, "row_id": rows.row_id[trees.row_index] if trees.n else np.zeros(0, np.int32),
        "name": list(trees.names), "source": [trees.source] * trees.n,
        "x_m": trees.xy[:, 0], "y_m": trees.xy[:, 1], "easting_m": en[:, 0], "northing_m": en[:, 1],
        "latitude_deg": wgs[:, 0], "longitude_deg": wgs[:, 1],
        "count": count, "mass_kg": iv.mass_kg, "mass_lo_kg": iv.lo_kg, "mass_hi_kg": iv.hi_kg,
        "diameter_mean_mm": _maybe(diameter_mean_mm), "trunk_diameter_mm": _maybe(trunk),
        "tcsa_cm2": _maybe(tcsa), "fruit_per_tcsa_cm2": _maybe(crop_load(count, tcsa)),
    }, where="yield trees")
