"""The semantic map's GIS layers: ``fruit_clusters``, ``canopy`` and ``occupancy`` in ``yield_map.gpkg`` (styled
like the others, their styles appended to ``layer_styles``) and the occupancy grid as ``occupancy.tif``.

Positions are ENU in the tables and go to the run's projected CRS through :class:`RunFrames`; an occupancy cell
is the polygon of its four projected corners, and the GeoTIFF's geotransform maps the ENU-aligned grid exactly
through three projected corners (the small rotation between ENU and the projected grid is kept).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa

from stages.common.frames import RunFrames
from stages.export.colors import quantile_classes
from stages.export.styles import (
    Symbol,
    graduated_qml,
    graduated_sld,
    layer_style_rows,
    single_qml,
    single_sld,
)

log = logging.getLogger(__name__)

GEOM = "geom"


def _en(frames: RunFrames, x: np.ndarray, y: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
    enu = np.c_[x, y, np.zeros(len(x)) if z is None else z]
    return frames.enu_to_projected(enu) if len(enu) else np.zeros((0, 2))


def _points(en: np.ndarray) -> pa.Array:
    import shapely

    return pa.array(shapely.to_wkb(shapely.points(en[:, 0], en[:, 1])) if len(en) else [], pa.binary())


def _geom(table: pa.Table, geom: pa.Array) -> pa.Table:
    # NaN metrics (a tree with too few points) are written as NULL, so the layer's columns are nullable
    table = table.cast(pa.schema([f.with_nullable(True) for f in table.schema]))
    return table.append_column(pa.field(GEOM, pa.binary(), metadata={b"ARROW:extension:name": b"geoarrow.wkb"}), geom)


def _cells(frames: RunFrames, occupancy: pa.Table) -> pa.Array:
    import shapely

    x, y = occupancy.column("x_m").to_numpy(), occupancy.column("y_m").to_numpy()
    h = occupancy.column("cell_m").to_numpy() / 2
    corners = [_en(frames, x + dx * h, y + dy * h) for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))]
    rings = np.stack(corners, 1)
    return pa.array(shapely.to_wkb(shapely.polygons(rings)) if len(x) else [], pa.binary())


def _styles(canopy: pa.Table) -> list[tuple[str, str, str, str]]:
    cluster = Symbol("marker", (215, 25, 28, 255), 1.6)
    occupied = Symbol("fill", (60, 60, 60, 200), 0.2, outline=(0, 0, 0, 0))
    cls = quantile_classes(np.nan_to_num(canopy.column("height_m").to_numpy()), 5, "YlGn")
    return [("fruit_clusters", single_qml(cluster), single_sld("fruit_clusters", cluster),
             "LiDAR fruit clusters (red markers)"),
            ("canopy", graduated_qml("height_m", cls, "marker", size_mm=3.0, label_unit="m"),
             graduated_sld("canopy", "height_m", cls, "marker", 3.0), "canopy: graduated colours by height_m"),
            ("occupancy", single_qml(occupied), single_sld("occupancy", occupied),
             "occupied cells of the 2D occupancy grid (dark grey)")]


def append_layers(gpkg: Path, frames: RunFrames, clusters: pa.Table, canopy: pa.Table, occupancy: pa.Table,
                  version: str) -> None:
    """Append the three layers and their default styles to an existing GeoPackage."""
    import pyogrio

    crs = f"EPSG:{frames.crs_epsg}"
    c_en = _en(frames, *(clusters.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")))
    t_en = _en(frames, *(canopy.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")))
    layers = [("fruit_clusters", _geom(clusters, _points(c_en)), "Point"),
              ("canopy", _geom(canopy, _points(t_en)), "Point"),
              ("occupancy", _geom(occupancy, _cells(frames, occupancy)), "Polygon")]
    for name, table, gtype in layers:
        pyogrio.write_arrow(table, gpkg, layer=name, driver="GPKG", geometry_name=GEOM, geometry_type=gtype, crs=crs,
                            append=True, layer_options={"FID": "fid"})
    pyogrio.write_arrow(pa.Table.from_pylist(layer_style_rows(_styles(canopy), GEOM)), gpkg, layer="layer_styles",
                        driver="GPKG", append=True)
    log.info("export: %s gains fruit_clusters (%d), canopy (%d), occupancy (%d cells)", Path(gpkg).name,
             clusters.num_rows, canopy.num_rows, occupancy.num_rows)


def write_occupancy_tif(path: Path, frames: RunFrames, occupancy: pa.Table) -> Path:
    """``occupancy.tif``: one uint8 band, 1 occupied, 0 free, 255 no data outside the grid's extent."""
    import rasterio
    from rasterio.transform import Affine

    ix, iy = occupancy.column("ix").to_numpy(), occupancy.column("iy").to_numpy()
    cell = float(occupancy.column("cell_m")[0].as_py()) if occupancy.num_rows else 1.0
    nx, ny = (int(ix.max()) + 1, int(iy.max()) + 1) if len(ix) else (1, 1)
    x0 = occupancy.column("x_m").to_numpy() - (ix + 0.5) * cell if len(ix) else np.zeros(1)
    y0 = occupancy.column("y_m").to_numpy() - (iy + 0.5) * cell if len(iy) else np.zeros(1)
    ox, oy = float(x0[0]), float(y0[0])
    # raster row 0 is the grid's north edge: pixel (col, row) -> ENU (ox + col * cell, oy + (ny - row) * cell)
    p0, px, py = _en(frames, np.array([ox, ox + cell, ox]), np.array([oy + ny * cell, oy + ny * cell,
                                                                      oy + (ny - 1) * cell]))
    transform = Affine(px[0] - p0[0], py[0] - p0[0], p0[0], px[1] - p0[1], py[1] - p0[1], p0[1])
    band = np.zeros((ny, nx), np.uint8)
    band[ny - 1 - iy, ix] = 1
    with rasterio.open(path, "w", driver="GTiff", width=nx, height=ny, count=1, dtype="uint8",
                       crs=f"EPSG:{frames.crs_epsg}", transform=transform, nodata=255, compress="deflate") as ds:
        ds.write(band, 1)
        ds.set_band_description(1, "occupancy: 1 obstacle 0.15-2.5 m above ground, 0 free")
    return Path(path)
