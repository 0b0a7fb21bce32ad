"""The yield stage: refined landmarks -> apples with size and mass, grid, rows, trees and a summary."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

import numpy as np
import pyarrow as pa

from schemas.errors import InputDataError, StageError
from schemas.types import Intrinsics
from stages.common.frames import RunFrames
from stages.yieldmap import harvest as hv
from stages.yieldmap.config import YieldConfig
from stages.yieldmap.grid import build_grid
from stages.yieldmap.layout import read_layout
from stages.yieldmap.polyline import project
from stages.yieldmap.rows import RowSet, TreeSet, infer_rows
from stages.yieldmap.size import apple_radius, box_sigma, reference_density, sphere_volume
from stages.yieldmap.summary import build_summary
from stages.yieldmap.tables import apples_table, grid_table, rows_table, trees_table
from stages.yieldmap.trees import assign_trees, place_trees
from stages.yieldmap.uncertainty import (Interval, covariance_factors, depth_sigma, draw_volumes,
                                         group_intervals)
from stages.yieldmap.views import size_views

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


def yield_map(landmarks_refined: pa.Table, observations: pa.Table, poses_refined: pa.Table, camera: pa.Table,
              georef: dict, layout: Path | Sequence[Path] | None = None,
              harvest: Path | Sequence[Path] | None = None, truth: Path | None = None, *,
              config: YieldConfig) -> dict:
    """Size, mass and spatial totals of the refined apple landmarks.

    Inputs: ``landmarks_refined`` (ENU positions and 3x3 marginal covariances),
    ``observations`` (box sizes per view), ``poses_refined`` (camera-to-ENU per
    frame, for the depths), ``camera`` (intrinsics), ``georef`` (origin and
    projected CRS), an optional row/tree ``layout`` file, an optional
    ``harvest`` CSV, and for synthetic runs the twin's ``truth`` folder.
    Outputs: ``apples``, ``grid``, ``rows``, ``trees`` (schemas in
    :mod:`schemas.yieldmap`) and ``yield_summary`` (totals with intervals,
    Table 3 and Table A1 figures, diagnostics, evaluation).
    """
    frames = RunFrames.from_georef(georef)
    intr = Intrinsics.from_camera_table(camera)
    layout_path = _one_path(layout, "yieldmap.rows.layout")
    harvest_path = _one_path(harvest, "yieldmap.harvest.path")
    lm = landmarks_refined.sort_by("track_id")
    ids = lm.column("track_id").to_numpy()
    if len(np.unique(ids)) != len(ids):
        raise InputDataError("landmarks_refined: track_id is not unique")
    xyz = _positions(lm)
    if not np.isfinite(xyz).all():
        raise InputDataError(f"landmarks_refined: {int((~np.isfinite(xyz).all(axis=1)).sum())} landmark(s) have "
                             "non-finite x_m/y_m/z_m [m]")
    n = len(ids)
    cov = np.stack(lm.column("cov_m2").to_numpy(zero_copy_only=False)) if n else np.zeros((0, 9))

    # ---- size and mass
    sc, uc, dc = config.size, config.uncertainty, config.density
    views = size_views(ids, xyz, observations, poses_refined, top=sc.top_views, inliers_only=sc.views == "inliers",
                       min_depth_m=sc.min_depth_m, rank_by=sc.rank_by,
                       image_size=None if sc.border_px is None else (intr.width, intr.height),
                       border_px=sc.border_px or 0.0)
    raw_radius = apple_radius(views, intr.fx, intr.fy, sc.model)
    lo_mm, hi_mm = sc.plausible_radius_mm
    implausible = np.isfinite(raw_radius) & ((raw_radius < lo_mm / 1000.0) | (raw_radius > hi_mm / 1000.0))
    if implausible.any():
        log.info("yield: %d landmark(s) measure outside %.0f-%.0f mm radius; their radius is imputed",
                 int(implausible.sum()), lo_mm, hi_mm)
    radius = np.where(implausible, np.nan, raw_radius)
    measured = np.isfinite(radius)
    if n and not measured.any():
        raise StageError(f"yield: none of the {n} landmarks has a usable size view (an observation with a box, a "
                         f"refined pose and depth >= {sc.min_depth_m} m)")
    radius_nom = np.where(measured, radius, np.median(radius[measured]) if measured.any() else np.nan)
    sigma_src = "config" if uc.box_sigma_px is not None else "estimated"
    sigma = float(uc.box_sigma_px) if uc.box_sigma_px is not None else box_sigma(views, radius, intr.fx, intr.fy,
                                                                                  model=sc.model)
    factors, n_bad_cov = covariance_factors(cov)
    if n_bad_cov:
        log.warning("yield: %d landmark covariance(s) are not finite; their position uncertainty is ignored",
                    n_bad_cov)
    d_sd = depth_sigma(views, factors)
    draws = draw_volumes(views, factors, radius, intr.fx, intr.fy, sigma, uc.samples, uc.seed, sc.model) if n else None
    volume = sphere_volume(radius_nom) if n else np.zeros(0)
    vdraws = draws.volume_m3 if draws is not None else np.zeros((0, uc.samples))
    rho = reference_density(dc.reference_diameter_m, dc.reference_mass_kg)

    def intervals(groups: np.ndarray, k: int) -> Interval:
        return group_intervals(groups, k, volume, vdraws, rho, dc.min_kg_m3, dc.max_kg_m3, uc.level)

    per_apple = intervals(np.arange(n), n)
    total = intervals(np.zeros(n, np.int64), 1)

    # ---- positions in the three frames, grid
    wgs = frames.enu_to_wgs84(xyz)
    en = frames.wgs84_to_projected(wgs[:, 0], wgs[:, 1])
    traj_en = frames.enu_to_projected(_positions(poses_refined))
    gc = config.grid
    grid = build_grid(en, traj_en, gc.size_m, gc.survey_radius_m, gc.max_cells)
    cell_count = np.bincount(grid.apple_cell, minlength=grid.n)
    cell_iv = intervals(grid.apple_cell, grid.n)

    # ---- rows and trees
    rows, trees = _rows_and_trees(config, frames, layout_path, xyz[:, :2])
    proj = project(xyz[:, :2], rows.lines)
    apple_row = proj.line.copy()
    if config.rows.max_row_distance_m is not None:
        apple_row[proj.distance_m > config.rows.max_row_distance_m] = -1
    if trees is None:
        trees = place_trees(rows, apple_row, proj.along_m, config.rows.tree_spacing_m)
        tree_limit = None
    else:
        tree_limit = config.rows.max_tree_distance_m
    apple_tree = assign_trees(trees, apple_row, xyz[:, :2], tree_limit)
    row_count = np.bincount(apple_row[apple_row >= 0], minlength=rows.n)
    row_iv = intervals(apple_row, rows.n)
    tree_count = np.bincount(apple_tree[apple_tree >= 0], minlength=trees.n)
    tree_iv = intervals(apple_tree, trees.n)

    # ---- harvest comparison, evaluation
    row_harvest = None
    if harvest_path is not None:
        hc = config.harvest
        record = hv.read_harvest(harvest_path, row_column=hc.row_column, tree_column=hc.tree_column,
                                 count_column=hc.count_column, mass_column=hc.mass_column)
        row_harvest = hv.compare(record, rows.names, rows.row_id, row_count, row_iv.mass_kg, trees.names,
                                 trees.tree_id, trees.row_index, tree_count, tree_iv.mass_kg)
    evaluation = None
    if truth is not None:
        from stages.yieldmap.truth import evaluate

        ec = config.evaluation
        evaluation = evaluate(Path(truth), frames, xyz, radius_nom, per_apple.mass_kg, float(total.lo_kg[0]),
                              float(total.hi_kg[0]), min_visible_frames=ec.min_visible_frames,
                              match_radius_m=ec.match_radius_m)

    radius_sd = np.std(draws.radius_m, axis=1) if draws is not None else np.zeros(0)
    source = np.where(measured, "measured", np.where(implausible, "implausible", "imputed"))
    apples = apples_table(ids, xyz, en, wgs, radius_nom, radius_sd, source, views.n_views, views, d_sd, volume,
                          per_apple, lm, apple_row, apple_tree, rows, trees, grid)
    grid_t = grid_table(grid, frames, cell_count, cell_iv)
    rows_t = rows_table(rows, frames, row_count, row_iv, row_harvest)
    trees_t = trees_table(trees, rows, frames, tree_count, tree_iv)
    summary = build_summary(config, frames, n=n, measured=measured, implausible=implausible, radius_m=radius_nom, radius_sd_m=radius_sd,
                            n_views=views.n_views, depth_sd_m=d_sd, box_sigma_px=sigma, box_sigma_source=sigma_src,
                            n_bad_cov=n_bad_cov, rho=rho, total=total, volume_m3=volume, grid=grid,
                            cell_count=cell_count, rows=rows, trees=trees, apple_row=apple_row,
                            apple_tree=apple_tree, row_harvest=row_harvest, evaluation=evaluation)
    log.info("yield: %d apples, %.1f kg [%.1f, %.1f] in %d cells, %d rows, %d trees", n, summary["mass_kg"]["nominal"],
             *summary["mass_kg"]["interval"], grid.n, rows.n, trees.n)
    return {"apples": apples, "grid": grid_t, "rows": rows_t, "trees": trees_t, "yield_summary": summary}


def _rows_and_trees(config: YieldConfig, frames: RunFrames, layout: Path | None,
                    xy: np.ndarray) -> tuple[RowSet, TreeSet | None]:
    rc = config.rows
    if layout is not None:
        return read_layout(layout, frames, layer=rc.layout_layer, row_field=rc.row_field, tree_field=rc.tree_field,
                           expected_spacing_m=rc.expected_spacing_m)
    rows = infer_rows(xy, expected_spacing_m=rc.expected_spacing_m, step_deg=rc.angle_step_deg,
                      bin_m=rc.profile_bin_m, sigma_m=rc.profile_sigma_m, min_row_apples=rc.min_row_apples)
    if rows.n:
        pos = rows.row_id.astype(np.int64) - 1
        if rc.reverse_numbering:
            pos = pos.max() - pos
        ids = (rc.first_row_id + pos).astype(np.int32)
        order = np.argsort(ids, kind="stable")
        rows = RowSet(ids[order], [f"row {int(i)}" for i in ids[order]], [rows.lines[i] for i in order],
                      rows.source, rows.info)
    return rows, None
