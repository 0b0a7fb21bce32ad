"""The density / mass grid: square cells aligned to multiples of Delta in the projected CRS (paper eq. 40).

Cell ``(ix, iy)`` covers ``[ix D, (ix + 1) D) x [iy D, (iy + 1) D)`` in easting and
northing, so grids of different runs (or of one run at two sizes that divide
each other) line up. A cell is part of the grid when it holds an apple or its
centre lies within the survey radius of the trajectory: an empty surveyed cell
is a measured zero, a cell outside is unknown (no-data in rasters).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.errors import ConfigError

_IY_SPAN = np.int64(1) << np.int64(32)


@dataclass(frozen=True)
class Grid:
    """Cells sorted by ``cell_id``; ``apple_cell`` is each apple's row in them."""

    size_m: float
    ix: np.ndarray
    iy: np.ndarray
    apple_cell: np.ndarray

    @property
    def cell_id(self) -> np.ndarray:
        return cell_ids(self.ix, self.iy)

    @property
    def n(self) -> int:
        return len(self.ix)


def cell_ids(ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
    """``ix * 2^32 + (iy mod 2^32)``: one int64 per cell, ordered by ``ix`` then ``iy`` for ``0 <= iy < 2^32``."""
    return np.asarray(ix, np.int64) * _IY_SPAN + np.mod(np.asarray(iy, np.int64), _IY_SPAN)


def build_grid(apples_en: np.ndarray, trajectory_en: np.ndarray, size_m: float, survey_radius_m: float,
               max_cells: int) -> Grid:
    """Grid of ``size_m`` cells over apples ``(N, 2)`` and the surveyed corridor of ``trajectory_en (M, 2)`` [m]."""
    from scipy.spatial import cKDTree

    apples_en = np.asarray(apples_en, float).reshape(-1, 2)
    trajectory_en = np.asarray(trajectory_en, float).reshape(-1, 2)
    trajectory_en = trajectory_en[np.isfinite(trajectory_en).all(axis=1)]
    a_ix = np.floor(apples_en[:, 0] / size_m).astype(np.int64)
    a_iy = np.floor(apples_en[:, 1] / size_m).astype(np.int64)
    ix_parts, iy_parts = [a_ix], [a_iy]
    if len(trajectory_en):
        lo = np.floor((trajectory_en.min(axis=0) - survey_radius_m) / size_m).astype(np.int64)
        hi = np.floor((trajectory_en.max(axis=0) + survey_radius_m) / size_m).astype(np.int64)
        nx, ny = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
        if nx * ny > max_cells:
            raise ConfigError(
                f"yieldmap.grid.size_m = {size_m} m gives {nx} x {ny} = {nx * ny} cells over the surveyed area, more "
                f"than yieldmap.grid.max_cells = {max_cells}; use a larger cell size")
        tree = cKDTree(trajectory_en)
        # query column by column so memory stays at one column of cell centres
        gx = np.arange(lo[0], hi[0] + 1)
        gy = np.arange(lo[1], hi[1] + 1)
        cy = (gy + 0.5) * size_m
        block = max(1, 2_000_000 // max(ny, 1))
        for s in range(0, nx, block):
            cols = gx[s:s + block]
            cx = (cols + 0.5) * size_m
            xx, yy = np.meshgrid(cx, cy, indexing="ij")
            d, _ = tree.query(np.column_stack([xx.ravel(), yy.ravel()]), k=1,
                              distance_upper_bound=survey_radius_m)
            near = np.isfinite(d)
            ii, jj = np.meshgrid(cols, gy, indexing="ij")
            ix_parts.append(ii.ravel()[near])
            iy_parts.append(jj.ravel()[near])
    ix = np.concatenate(ix_parts)
    iy = np.concatenate(iy_parts)
    ids, first = np.unique(cell_ids(ix, iy), return_index=True)
    ix, iy = ix[first], iy[first]
    apple_cell = np.searchsorted(ids, cell_ids(a_ix, a_iy))
    return Grid(float(size_m), ix, iy, apple_cell)
