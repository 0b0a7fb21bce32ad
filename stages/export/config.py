"""Configuration of the export stage."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from stages.config import StageConfig


class ExportConfig(StageConfig):
    """GIS and data deliverables: GeoPackage (with a QGIS project), map PDF/PNG, KML/KMZ, GeoTIFF, PLY, CSV, MOT, TUM."""

    gpkg_version: Literal["1.2", "1.3"] = "1.3"
    """GeoPackage version written (GDAL >= 3.9 defaults to 1.4, which GDAL 3.6 / QGIS 3.22 warn about)"""
    classes: int = Field(5, ge=2, le=12)
    """graduated-colour classes of the styled layers (quantiles of the non-zero values) [-]"""
    colormap: str = "YlOrRd"
    """matplotlib colour map of the graduated styles, the rendered raster and the KML cells"""

    nodata: float = -9999.0
    """no-data value of the rasters (cells outside the surveyed area) [kg]"""
    kml_cells: Literal["with_apples", "surveyed"] = "with_apples"
    """grid cells written to the KML: those holding apples (smaller file) or every surveyed cell"""
    mot_visible_only: bool = True
    """MOT export: only rows where the tracker saw the apple (False: propagated rows too)"""
    map_renderer: Literal["auto", "qgis", "matplotlib"] = "auto"
    """who draws yield_map.pdf/.png: QGIS's print layout when its Python bindings are installed (auto), QGIS
    or fail (qgis), or always the matplotlib sheet (matplotlib; the GeoPackage then holds no QGIS project)"""
    map_dpi: int = Field(150, ge=50, le=600)
    """resolution of yield_map.png [dots per inch]"""

    @field_validator("colormap")
    @classmethod
    def _known_colormap(cls, name: str) -> str:
        # imported only when the config names a colour map: matplotlib is slow to import
        from matplotlib import colormaps

        if name not in colormaps:
            some = sorted(n for n in colormaps if n.lower().startswith(name[:2].lower()) and not n.endswith("_r"))
            raise ValueError(f"unknown matplotlib colour map {name[:40]!r} (for example "
                             f"{', '.join(some[:5]) or 'YlOrRd, viridis'})")
        return name
