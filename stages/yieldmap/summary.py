"""The ``yield_summary`` document: totals with intervals (paper Table 3), diagnostics, harvest and evaluation."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.reports.common import GeodeticOrigin, Spread
from schemas.reports.yield_summary import (Density, Evaluation, GradeTotal, GridSummary, Harvest, Mass, Radius,
                                           RowsSummary, Size, TreesSummary, YieldSummary, ZonesSummary)
from stages.common.frames import RunFrames
from stages.yieldmap.config import YieldConfig
from stages.yieldmap.grid import Grid
from stages.yieldmap.plausibility import robust_cv
from stages.yieldmap.rows import RowSet, TreeSet
from stages.yieldmap.sizing import ApplesSizing
from stages.yieldmap.uncertainty import Interval
from stages.yieldmap.zones import ZONES

METHOD = (
    "radius: median over the largest-box views of D/2, D = (w z/fx + h z/fy)/2 with z the landmark depth in the "
    "refined camera; mass = rho 4/3 pi r^3 with rho from the reference fruit; interval: Monte Carlo over each "
    "landmark's marginal covariance (depth, correlated across its views) and box-size noise, group draws summed "
    "per draw, central quantiles of the volume, combined with the density range as [rho_min V_lo, rho_max V_hi]"
)


def _spread(v: np.ndarray, scale: float = 1.0) -> dict:
    """Mean, median, p05, p95 of the finite values of ``v`` times ``scale`` (all None without any)."""
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"mean": None, "median": None, "p05": None, "p95": None}
    return {"mean": scale * float(v.mean()), "median": scale * float(np.median(v)),
            "p05": scale * float(np.percentile(v, 5)), "p95": scale * float(np.percentile(v, 95))}


def counts(sz: ApplesSizing) -> dict:
    """The four top-level counts: apples, measured, imputed, implausible size."""
    n = len(sz.measured)
    return {"count": n, "count_measured": int(sz.measured.sum()), "count_imputed": int(n - sz.measured.sum()),
            "count_implausible_size": int(sz.implausible.sum()), "count_size_outliers": int(sz.outlier.sum()),
            "diameter_mm": Spread(**_spread(sz.radius_m, 2000.0)),
            "diameter_robust_cv": robust_cv(sz.radius_m[sz.measured])}


def grades_summary(size_grades: pa.Table) -> list[GradeTotal]:
    """The block's lines of the ``size_grades`` table."""
    block = size_grades.filter(pc.equal(size_grades.column("scope"), "block"))
    return [GradeTotal(**{k: r[k] for k in ("grade", "lo_mm", "hi_mm", "count", "mass_kg")})
            for r in block.to_pylist()]


def zones_summary(method: str, zone: list[str | None], kg_per_m2: np.ndarray, mass_kg: np.ndarray) -> ZonesSummary:
    """Cells and mass per zone and the class breaks (the smallest kg/m^2 of the medium and high zones)."""
    z = np.array([v or "" for v in zone], dtype=object)
    cells = {k: int((z == k).sum()) for k in ZONES}
    mass = {k: float(mass_kg[z == k].sum()) for k in ZONES}
    breaks = [float(kg_per_m2[z == k].min()) for k in ZONES[1:] if (z == k).any()]
    return ZonesSummary(method=method, breaks_kg_m2=breaks, cells=cells, mass_kg=mass)


def density(config: YieldConfig, rho: float) -> Density:
    dc = config.density
    return Density(nominal=rho, min=dc.min_kg_m3, max=dc.max_kg_m3, reference_diameter_m=dc.reference_diameter_m,
                   reference_mass_kg=dc.reference_mass_kg)


def mass(config: YieldConfig, total: Interval, v_tot: float) -> Mass:
    dc = config.density
    return Mass(nominal=float(total.mass_kg[0]), interval=(float(total.lo_kg[0]), float(total.hi_kg[0])),
                measurement_interval=(float(total.measurement_lo_kg[0]), float(total.measurement_hi_kg[0])),
                density_range=(dc.min_kg_m3 * v_tot, dc.max_kg_m3 * v_tot), level=config.uncertainty.level,
                samples=config.uncertainty.samples, method=METHOD)


def radius(sz: ApplesSizing) -> Radius:
    sd = sz.radius_sd_m
    return Radius(**_spread(sz.radius_m, 1000.0), sd_median=float(1000.0 * np.median(sd)) if len(sd) else None)


def size(config: YieldConfig, sz: ApplesSizing) -> Size:
    return Size(top_views=config.size.top_views, views=config.size.views,
                views_per_apple=Spread(**_spread(sz.n_views.astype(float))), box_sigma_px=sz.box_sigma_px,
                box_sigma_source=sz.box_sigma_source, covariances_not_finite=sz.n_bad_cov,
                depth_sd_m=Spread(**_spread(sz.depth_sd_m)), score_slope=sz.score_slope,
                box_scale=config.size.box_scale)


def grid_summary(config: YieldConfig, frames: RunFrames, grid: Grid, cell_count: np.ndarray) -> GridSummary:
    return GridSummary(size_m=grid.size_m, crs_epsg=frames.crs_epsg, cells=grid.n,
                       cells_with_apples=int((cell_count > 0).sum()), surveyed_area_m2=float(grid.n * grid.size_m ** 2),
                       survey_radius_m=config.grid.survey_radius_m,
                       max_count_per_cell=int(cell_count.max()) if grid.n else 0)


def rows_summary(rows: RowSet, apple_row: np.ndarray) -> RowsSummary:
    return RowsSummary(source=rows.source, count=rows.n, unassigned_apples=int((apple_row < 0).sum()), **rows.info)


def trees_summary(trees: TreeSet, apple_tree: np.ndarray, table: pa.Table) -> TreesSummary:
    load = table.column("fruit_per_tcsa_cm2").to_numpy(zero_copy_only=False).astype(float)
    diam = table.column("diameter_mean_mm").to_numpy(zero_copy_only=False).astype(float)
    n_tcsa = int(np.isfinite(load).sum())
    return TreesSummary(source=trees.source, count=trees.n, unassigned_apples=int((apple_tree < 0).sum()),
                        fruitless=int(trees.n - len(np.unique(apple_tree[apple_tree >= 0]))), with_tcsa=n_tcsa,
                        crop_load_per_cm2=Spread(**_spread(load)) if n_tcsa else None,
                        diameter_mean_mm=Spread(**_spread(diam)), **trees.info)


def build_summary(config: YieldConfig, frames: RunFrames, sizing: ApplesSizing, rho: float, total: Interval,
                  grid: GridSummary, rows: RowsSummary, trees: TreesSummary, harvest: dict | None,
                  evaluation: dict | None, grades: list[GradeTotal] | None = None,
                  zones: ZonesSummary | None = None, corrected: dict[str, float] | None = None) -> YieldSummary:
    """The run's :class:`YieldSummary` from its parts (``harvest``/``evaluation``: the comparison dicts or None)."""
    origin = frames.origin
    return YieldSummary(
        **counts(sizing), density_kg_m3=density(config, rho), volume_m3=float(sizing.volume_m3.sum()),
        mass_kg=mass(config, total, float(sizing.volume_m3.sum())), radius_mm=radius(sizing),
        size=size(config, sizing), grid=grid, rows=rows, trees=trees, grades=grades or [], zones=zones,
        grades_noise_corrected=corrected,
        harvest=None if harvest is None else Harvest.model_validate(harvest),
        evaluation=None if evaluation is None else Evaluation.model_validate(evaluation),
        origin=GeodeticOrigin(latitude_deg=origin[0], longitude_deg=origin[1], altitude_m=origin[2]),
        crs_epsg=frames.crs_epsg)
