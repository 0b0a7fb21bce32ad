"""The grid table as a dense north-up raster over the surveyed cells' bounding box."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa


@dataclass(frozen=True)
class GridRaster:
    """Bands ``(B, H, W)`` with no-data outside the surveyed cells; ``transform`` maps pixel -> projected metres."""

    bands: np.ndarray
    names: tuple[str, ...]
    size_m: float
    west_m: float
    north_m: float
    surveyed: np.ndarray

    @property
    def transform(self):
        from affine import Affine

        return Affine(self.size_m, 0.0, self.west_m, 0.0, -self.size_m, self.north_m)


def grid_raster(grid: pa.Table, columns: tuple[str, ...], nodata: float) -> GridRaster:
    """Rasterise ``columns`` of the grid table (one band each); row 0 is the northernmost cell row."""
    ix = grid.column("ix").to_numpy()
    iy = grid.column("iy").to_numpy()
    if len(ix) == 0:
        return GridRaster(np.full((len(columns), 1, 1), nodata, np.float32), columns, 1.0, 0.0, 1.0,
                          np.zeros((1, 1), bool))
    size = float(grid.column("size_m")[0].as_py())
    x0, y1 = int(ix.min()), int(iy.max())
    w, h = int(ix.max()) - x0 + 1, y1 - int(iy.min()) + 1
    r, c = y1 - iy, ix - x0
    bands = np.full((len(columns), h, w), nodata, np.float32)
    for b, name in enumerate(columns):
        bands[b, r, c] = grid.column(name).to_numpy()
    surveyed = np.zeros((h, w), bool)
    surveyed[r, c] = True
    return GridRaster(bands, columns, size, x0 * size, (y1 + 1) * size, surveyed)
