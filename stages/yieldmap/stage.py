"""The yield stage: refined landmarks -> apples with size and mass, grid, rows, trees and a summary."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas.errors import InputDataError
from schemas.reports.georef import GeorefReport
from schemas.reports.yield_summary import LidarCrossCheck
from schemas.types import Intrinsics
from stages.common.frames import RunFrames
from stages.yieldmap import harvest as hv
from stages.yieldmap.config import YieldConfig
from stages.yieldmap.cropload import TRUNK_SOURCES
from stages.yieldmap.grades import Grades, noise_corrected_counts, size_grades_table
from stages.yieldmap.grid import build_grid
from stages.yieldmap.layout import read_layout
from stages.yieldmap.layout_csv import CsvColumns
from stages.yieldmap.polyline import project
from stages.yieldmap.rows import RowSet, TreeSet, infer_rows
from stages.yieldmap.size import reference_density
from stages.yieldmap.sizing import ApplesSizing, size_apples
from stages.yieldmap.summary import (build_summary, grades_summary, grid_summary, rows_summary, trees_summary,
                                      zones_summary)
from stages.yieldmap.tables import AppleColumns, apples_table, grid_table, rows_table, trees_table
from stages.yieldmap.trees import assign_trees, place_trees
from stages.yieldmap.uncertainty import Interval, group_intervals
from stages.yieldmap.zones import classify

log = logging.getLogger(__name__)


def _one_path(value: Path | Sequence[Path] | None, what: str) -> Path | None:
    """Accept ``None``, a path, or the engine's list of resolved raw-input paths (empty or one)."""
    if value is None or isinstance(value, (str, Path)):
        return Path(value) if value is not None else None
    paths = list(value)
    if len(paths) > 1:
        raise InputDataError(f"yield: {what} resolves to {len(paths)} files ({paths}); give one file")
    return Path(paths[0]) if paths else None


def _positions(table: pa.Table) -> np.ndarray:
    if table.num_rows == 0:
        return np.zeros((0, 3))
    return np.stack([table.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], axis=1)


@dataclass(frozen=True)
class MapInputs:
    """What the identity evaluation reads of the map: landmark ids ``(N,)`` (the apples' order), their
    observations (schemas.landmarks.OBSERVATIONS) and the refined poses (schemas.landmarks.POSES_REFINED)."""

    landmark_id: np.ndarray
    observations: pa.Table
    poses_refined: pa.Table


def yield_map(landmarks_refined: pa.Table, observations: pa.Table, poses_refined: pa.Table, camera: pa.Table,
              georef: GeorefReport, layout: Path | Sequence[Path] | None = None,
              harvest: Path | Sequence[Path] | None = None, truth: Path | None = None,
              fruit_clusters: pa.Table | None = None, tracks: pa.Table | None = None, *,
              config: YieldConfig) -> dict:
    """Size, mass and spatial totals of the refined apple landmarks.

    Inputs: ``landmarks_refined`` (ENU positions and 3x3 marginal covariances),
    ``observations`` (box sizes per view), ``poses_refined`` (camera-to-ENU per
    frame, for the depths), ``camera`` (intrinsics), ``georef`` (the georef report:
    origin and projected CRS), an optional row/tree ``layout`` file, an optional
    ``harvest`` CSV, for synthetic runs the twin's ``truth`` folder, and the ``tracks`` (which boxes a detection
    measured, with its score, for the size views).
    Outputs: ``apples``, ``grid``, ``rows``, ``trees``, ``size_grades`` (schemas in
    :mod:`schemas.yieldmap`) and ``yield_summary`` (a
    :class:`schemas.reports.yield_summary.YieldSummary`: totals with intervals,
    Table 3 and Table A1 figures, diagnostics, evaluation).
    """
    frames = RunFrames.from_origin(georef.origin, georef.crs_epsg)
    intr = Intrinsics.from_camera_table(camera)
    lm, ids, xyz, cov = _landmarks(landmarks_refined)
    n = len(ids)
    sizing = size_apples(config, ids, xyz, cov, observations, poses_refined, intr, tracks)
    rho = reference_density(config.density.reference_diameter_m, config.density.reference_mass_kg)
    intervals = partial(_intervals, config, sizing, rho)
    per_apple = intervals(np.arange(n), n)
    total = intervals(np.zeros(n, np.int64), 1)

    wgs = frames.enu_to_wgs84(xyz)
    en = frames.wgs84_to_projected(wgs[:, 0], wgs[:, 1])
    gc = config.grid
    grid = build_grid(en, frames.enu_to_projected(_positions(poses_refined)), gc.size_m, gc.survey_radius_m,
                      gc.max_cells)
    cell_count = np.bincount(grid.apple_cell, minlength=grid.n)
    place = _place(config, frames, _one_path(layout, "yieldmap.rows.layout"), xyz[:, :2])
    row_count = np.bincount(place.apple_row[place.apple_row >= 0], minlength=place.rows.n)
    row_iv = intervals(place.apple_row, place.rows.n)
    tree_count = np.bincount(place.apple_tree[place.apple_tree >= 0], minlength=place.trees.n)
    tree_iv = intervals(place.apple_tree, place.trees.n)

    row_harvest = _harvest(config, _one_path(harvest, "yieldmap.harvest.path"), place, row_count, row_iv, tree_count,
                           tree_iv)
    grades = Grades(config.grades.edges_mm)
    cols = AppleColumns(ids, xyz, en, wgs, sizing, per_apple, lm, place.apple_row, place.apple_tree, place.rows,
                        place.trees, grid, grades)
    cell_iv = intervals(grid.apple_cell, grid.n)
    kg_m2 = cell_iv.mass_kg / grid.size_m ** 2
    zone = classify(kg_m2, cell_count > 0, config.zones.method)
    trees = trees_table(place.trees, place.rows, frames, tree_count, tree_iv,
                        _group_mean(cols.diameter_mm, place.apple_tree, place.trees.n),
                        TRUNK_SOURCES[config.crop_load.trunk_source](place.trees))
    size_grades = size_grades_table(grades, cols.diameter_mm, per_apple.mass_kg, place.apple_row, place.rows.row_id)
    corrected = None if config.grades.fruit_cv is None else dict(zip(grades.labels, noise_corrected_counts(
        grades, cols.diameter_mm, sizing.measured, config.grades.fruit_cv).tolist()))
    evaluation = _evaluate(config, truth, frames, xyz, sizing, per_apple, total, place.trees, trees, grades,
                           corrected, MapInputs(ids, observations, poses_refined))
    summary = build_summary(config, frames, sizing, rho, total, grid_summary(config, frames, grid, cell_count),
                            rows_summary(place.rows, place.apple_row),
                            trees_summary(place.trees, place.apple_tree, trees),
                            row_harvest.report if row_harvest is not None else None, evaluation,
                            grades_summary(size_grades), zones_summary(config.zones.method, zone, kg_m2,
                                                                       cell_iv.mass_kg), corrected)
    if fruit_clusters is not None:  # the semantic map's independent count (stages/yieldmap/crosscheck.py)
        from stages.yieldmap.crosscheck import crosscheck

        check = LidarCrossCheck.model_validate(crosscheck(
            fruit_clusters, place.rows, place.trees, row_count, tree_count, config.rows.max_row_distance_m,
            config.rows.max_tree_distance_m))
        summary = summary.model_copy(update={"lidar_crosscheck": check})
    log.info("yield: %d apples, %.1f kg [%.1f, %.1f] in %d cells, %d rows, %d trees", n, summary.mass_kg.nominal,
             *summary.mass_kg.interval, grid.n, place.rows.n, place.trees.n)
    return {"apples": apples_table(cols), "grid": grid_table(grid, frames, cell_count, cell_iv, zone),
            "rows": rows_table(place.rows, frames, row_count, row_iv, row_harvest), "trees": trees,
            "size_grades": size_grades, "yield_summary": summary}


def _group_mean(values: np.ndarray, groups: np.ndarray, k: int) -> np.ndarray:
    """Mean of ``values`` over each group ``0..k-1`` (NaN for an empty group; ``groups < 0``: in none)."""
    inside = groups >= 0
    n = np.bincount(groups[inside], minlength=k)
    total = np.bincount(groups[inside], weights=values[inside], minlength=k)
    return np.where(n > 0, total / np.maximum(n, 1), np.nan)


def _landmarks(landmarks_refined: pa.Table) -> tuple[pa.Table, np.ndarray, np.ndarray, np.ndarray]:
    """The landmarks sorted by ``track_id``, their ids ``(N,)``, ENU ``(N, 3)`` [m] and covariances ``(N, 9)``
    [m^2]; raises on duplicate ids or non-finite positions."""
    lm = landmarks_refined.sort_by("track_id")
    ids = lm.column("track_id").to_numpy()
    if len(np.unique(ids)) != len(ids):
        raise InputDataError("landmarks_refined: track_id is not unique")
    xyz = _positions(lm)
    if not np.isfinite(xyz).all():
        raise InputDataError(f"landmarks_refined: {int((~np.isfinite(xyz).all(axis=1)).sum())} landmark(s) have "
                             "non-finite x_m/y_m/z_m [m]")
    cov = np.stack(lm.column("cov_m2").to_numpy(zero_copy_only=False)) if len(ids) else np.zeros((0, 9))
    return lm, ids, xyz, cov


def _intervals(config: YieldConfig, sizing: ApplesSizing, rho: float, groups: np.ndarray, k: int) -> Interval:
    """Mass [kg] with intervals of the ``k`` groups of apples labelled by ``groups`` (-1: in none)."""
    dc = config.density
    return group_intervals(groups, k, sizing.volume_m3, sizing.volume_draws_m3, rho, dc.min_kg_m3, dc.max_kg_m3,
                           config.uncertainty.level)


@dataclass(frozen=True)
class Placement:
    """The rows and trees of the run and each apple's row and tree index (-1: none)."""

    rows: RowSet
    trees: TreeSet
    apple_row: np.ndarray
    apple_tree: np.ndarray


def _place(config: YieldConfig, frames: RunFrames, layout: Path | None, xy: np.ndarray) -> Placement:
    """Rows and trees (from the layout file, or inferred from the apples' ENU ``xy`` ``(N, 2)`` [m]) and the
    apples' assignment to them."""
    rows, trees = _rows_and_trees(config, frames, layout, xy)
    proj = project(xy, rows.lines)
    apple_row = proj.line.copy()
    if config.rows.max_row_distance_m is not None:
        apple_row[proj.distance_m > config.rows.max_row_distance_m] = -1
    if trees is None:
        trees = place_trees(rows, apple_row, proj.along_m, config.rows.tree_spacing_m, config.rows.end_tree_share)
        tree_limit = None
    else:
        tree_limit = config.rows.max_tree_distance_m
    return Placement(rows, trees, apple_row, assign_trees(trees, apple_row, xy, tree_limit))


def _harvest(config: YieldConfig, path: Path | None, place: Placement, row_count: np.ndarray, row_iv: Interval,
             tree_count: np.ndarray, tree_iv: Interval) -> hv.RowHarvest | None:
    """The map's rows/trees against the harvest CSV (None without one)."""
    if path is None:
        return None
    hc = config.harvest
    record = hv.read_harvest(path, row_column=hc.row_column, tree_column=hc.tree_column,
                             count_column=hc.count_column, mass_column=hc.mass_column)
    rows, trees = place.rows, place.trees
    return hv.compare(record, rows.names, rows.row_id, row_count, row_iv.mass_kg, trees.names, trees.tree_id,
                      trees.row_index, tree_count, tree_iv.mass_kg)


def _evaluate(config: YieldConfig, truth: Path | None, frames: RunFrames, xyz: np.ndarray, sizing: ApplesSizing,
              per_apple: Interval, total: Interval, tree_set: TreeSet, trees: pa.Table,
              grades: Grades, corrected: dict[str, float] | None, inputs: MapInputs) -> dict | None:
    """The map against the twin's truth folder (None without one); the identity table when it has MOT boxes."""
    if truth is None:
        return None
    from schemas.ground_truth import truth_path
    from stages.yieldmap.evaluate import MapApples, MapViews, evaluate
    from stages.yieldmap.evaluate_trees import MapTrees

    ec = config.evaluation
    apples = MapApples(xyz, sizing.radius_m, per_apple.mass_kg, float(total.lo_kg[0]), float(total.hi_kg[0]),
                       sizing.n_views, sizing.source)
    tcsa = trees.column("tcsa_cm2").to_numpy(zero_copy_only=False).astype(float)
    map_trees = MapTrees(tree_set.xy, tree_set.tree_id, trees.column("count").to_numpy(), tcsa)
    views = None
    if truth_path(truth, "mot_gt").is_file():
        poses = inputs.poses_refined
        fid = poses.column("frame_id").to_numpy() if poses.num_rows else np.zeros(0, np.int64)
        views = MapViews(inputs.landmark_id, inputs.observations, dict(zip(fid.tolist(), _positions(poses))))
    return evaluate(Path(truth), frames, apples, views, min_visible_frames=ec.min_visible_frames,
                    match_radius_m=ec.match_radius_m, trees=map_trees, grades=grades, corrected_grades=corrected,
                    tree_spacing_m=config.rows.tree_spacing_m, tree_tolerance_m=ec.tree_tolerance_m,
                    identity_min_iou=ec.identity_min_iou)


def _rows_and_trees(config: YieldConfig, frames: RunFrames, layout: Path | None,
                    xy: np.ndarray) -> tuple[RowSet, TreeSet | None]:
    rc = config.rows
    if layout is not None:
        csv = CsvColumns(row=rc.row_field, tree=rc.tree_field, x=rc.x_field, y=rc.y_field, spacing=rc.spacing_field,
                         trunk=rc.trunk_field, crs=rc.layout_crs)
        return read_layout(layout, frames, layer=rc.layout_layer, row_field=rc.row_field, tree_field=rc.tree_field,
                           expected_spacing_m=rc.expected_spacing_m, trunk_field=rc.trunk_field, csv=csv)
    rows = infer_rows(xy, expected_spacing_m=rc.expected_spacing_m, step_deg=rc.angle_step_deg,
                      bin_m=rc.profile_bin_m, sigma_m=rc.profile_sigma_m, min_row_apples=rc.min_row_apples,
                      corner=rc.origin_corner, gap_rows=rc.gap_rows)
    if rows.n:
        pos = rows.row_id.astype(np.int64) - 1
        if rc.reverse_numbering:
            pos = pos.max() - pos
        ids = (rc.first_row_id + pos).astype(np.int32)
        order = np.argsort(ids, kind="stable")
        rows = RowSet(ids[order], [f"row {int(i)}" for i in ids[order]], [rows.lines[i] for i in order],
                      rows.source, rows.info)
    return rows, None
