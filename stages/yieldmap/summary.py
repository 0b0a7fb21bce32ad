"""The ``yield_summary`` document: totals with intervals (paper Table 3), diagnostics, harvest and evaluation."""

from __future__ import annotations

import numpy as np

from stages.common.frames import RunFrames
from stages.yieldmap.config import YieldConfig
from stages.yieldmap.grid import Grid
from stages.yieldmap.harvest import RowHarvest
from stages.yieldmap.rows import RowSet, TreeSet
from stages.yieldmap.uncertainty import Interval

METHOD = (
    "radius: median over the largest-box views of D/2, D = (w z/fx + h z/fy)/2 with z the landmark depth in the "
    "refined camera; mass = rho 4/3 pi r^3 with rho from the reference fruit; interval: Monte Carlo over each "
    "landmark's marginal covariance (depth, correlated across its views) and box-size noise, group draws summed "
    "per draw, central quantiles of the volume, combined with the density range as [rho_min V_lo, rho_max V_hi]"
)


def _stats(v: np.ndarray) -> dict:
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"mean": None, "median": None, "p05": None, "p95": None}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "p05": float(np.percentile(v, 5)),
            "p95": float(np.percentile(v, 95))}


def build_summary(config: YieldConfig, frames: RunFrames, *, n: int, measured: np.ndarray, implausible: np.ndarray,
                  radius_m: np.ndarray,
                  radius_sd_m: np.ndarray, n_views: np.ndarray, depth_sd_m: np.ndarray, box_sigma_px: float,
                  box_sigma_source: str, n_bad_cov: int, rho: float, total: Interval, volume_m3: np.ndarray,
                  grid: Grid, cell_count: np.ndarray, rows: RowSet, trees: TreeSet, apple_row: np.ndarray,
                  apple_tree: np.ndarray, row_harvest: RowHarvest | None, evaluation: dict | None) -> dict:
    """All figures of the run's yield as a JSON-able dict (keys documented inline)."""
    dc = config.density
    v_tot = float(volume_m3.sum())
    return {
        "count": n,
        "count_measured": int(measured.sum()),
        "count_imputed": int(n - measured.sum()),
        "count_implausible_size": int(implausible.sum()),
        "density_kg_m3": {"nominal": rho, "min": dc.min_kg_m3, "max": dc.max_kg_m3,
                          "reference_diameter_m": dc.reference_diameter_m,
                          "reference_mass_kg": dc.reference_mass_kg},
        "volume_m3": v_tot,
        "mass_kg": {
            "nominal": float(total.mass_kg[0]),
            "interval": [float(total.lo_kg[0]), float(total.hi_kg[0])],
            "measurement_interval": [float(total.measurement_lo_kg[0]), float(total.measurement_hi_kg[0])],
            "density_range": [dc.min_kg_m3 * v_tot, dc.max_kg_m3 * v_tot],
            "level": config.uncertainty.level,
            "samples": config.uncertainty.samples,
            "method": METHOD,
        },
        "radius_mm": {**{k: (None if v is None else 1000.0 * v) for k, v in _stats(radius_m).items()},
                      "sd_median": float(1000.0 * np.median(radius_sd_m)) if len(radius_sd_m) else None},
        "size": {"top_views": config.size.top_views, "views": config.size.views,
                 "views_per_apple": _stats(n_views.astype(float)), "box_sigma_px": box_sigma_px,
                 "box_sigma_source": box_sigma_source, "covariances_not_finite": n_bad_cov,
                 "depth_sd_m": _stats(depth_sd_m)},
        "grid": {"size_m": grid.size_m, "crs_epsg": frames.crs_epsg, "cells": grid.n,
                 "cells_with_apples": int((cell_count > 0).sum()),
                 "surveyed_area_m2": float(grid.n * grid.size_m ** 2),
                 "survey_radius_m": config.grid.survey_radius_m,
                 "max_count_per_cell": int(cell_count.max()) if grid.n else 0},
        "rows": {"source": rows.source, "count": rows.n, "unassigned_apples": int((apple_row < 0).sum()),
                 **{k: v for k, v in rows.info.items()}},
        "trees": {"source": trees.source, "count": trees.n, "unassigned_apples": int((apple_tree < 0).sum()),
                  "fruitless": int(trees.n - len(np.unique(apple_tree[apple_tree >= 0]))),
                  **{k: v for k, v in trees.info.items()}},
        "harvest": row_harvest.report if row_harvest is not None else None,
        "evaluation": evaluation,
        "origin": {"latitude_deg": frames.origin[0], "longitude_deg": frames.origin[1],
                   "altitude_m": frames.origin[2]},
        "crs_epsg": frames.crs_epsg,
    }
