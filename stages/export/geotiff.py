"""GeoTIFF deliverable ``mass.tif``: band 1 nominal mass [kg] and band 2 apple count per grid cell.

North-up, in the run's projected CRS, cell size Delta; cells outside the
surveyed area are no-data. The band sums are the map's totals.
"""

from __future__ import annotations

import logging
from pathlib import Path

from stages.export.base import ExportBundle
from stages.export.raster import grid_raster

log = logging.getLogger(__name__)


class GeoTiffExporter:
    """``mass.tif``."""

    filename = "mass.tif"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        import rasterio

        cfg = bundle.config
        gr = grid_raster(bundle.grid, ("mass_kg", "count"), cfg.nodata)
        _, h, w = gr.bands.shape
        with rasterio.open(path, "w", driver="GTiff", width=w, height=h, count=2, dtype="float32",
                           crs=f"EPSG:{bundle.frames.crs_epsg}", transform=gr.transform, nodata=cfg.nodata,
                           compress="deflate", tiled=w >= 256 and h >= 256) as ds:
            ds.write(gr.bands)
            ds.set_band_description(1, "mass_kg: nominal apple mass per cell [kg]")
            ds.set_band_description(2, "count: apples per cell")
            ds.units = ("kg", "1")  # GDAL's band unit type (gdalinfo: "Unit Type: kg"), not a plain tag
            ds.update_tags(1, unit="kg")
            ds.update_tags(2, unit="1")
            ds.update_tags(cell_size_m=str(gr.size_m), total_mass_kg=str(bundle.summary.mass_kg.nominal),
                           total_count=str(bundle.summary.count))
        log.info("export: wrote %s (%d x %d cells)", Path(path).name, w, h)
        return Path(path)
