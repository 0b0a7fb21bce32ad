"""GeoPackage deliverable ``yield_map.gpkg``: styled vector layers and mass rasters in the projected CRS.

Layers: ``apples`` (points, graduated by ``mass_g``, marker size from
``radius_mm``), ``grid`` (square polygons, graduated by ``mass_kg``), ``rows``
(lines, graduated by ``mass_kg``, labelled by name), ``trees`` (points,
graduated by ``mass_kg``, labelled with name and kg), ``yield_zones`` (the grid
cells by ``zone``, categorised) and ``crop_load`` (trees by
``fruit_per_tcsa_cm2``) when the yield tables carry those columns,
``trajectory_fused`` and ``trajectory_refined`` (one line each), the attribute
tables ``size_grades`` (when the yield stage provides it) and ``layer_styles`` (QGIS reads each layer's default style from it), and two
rasters: ``mass_kg`` (Float32 gridded coverage, unit kg, no-data outside the
surveyed cells, tile statistics over the valid cells) and ``mass_kg_rendered``
(RGBA picture of it, so viewers that do not read raster styles from the
GeoPackage still show it coloured). The graduated styles of grid, rows and
trees start with a grey class ``[0, 0]``: cells and trees without fruit are
drawn, not left out. Written with GeoPackage version 1.2 or 1.3 (``VERSION``).
The QGIS project with the print layout is added afterwards by
:mod:`stages.export.map_layout`.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa

from stages.export.base import ExportBundle
from stages.export.colors import quantile_classes
from stages.export.raster import grid_raster
from stages.export.styles import (
    Label,
    Symbol,
    categorized_qml,
    categorized_sld,
    graduated_qml,
    graduated_sld,
    layer_style_rows,
    single_qml,
    single_sld,
    with_aliases,
)

log = logging.getLogger(__name__)

GEOM = "geom"
RASTER = "mass_kg"
RASTER_RENDERED = "mass_kg_rendered"
ZONES = "yield_zones"
GRADES = "size_grades"
CROP_LOAD = "crop_load"


def _wkb_points(x: np.ndarray, y: np.ndarray) -> pa.Array:
    import shapely

    return pa.array(shapely.to_wkb(shapely.points(x, y)), pa.binary())


def _cells(grid: pa.Table) -> pa.Array:
    import shapely

    x0 = grid.column("easting_min_m").to_numpy()
    y0 = grid.column("northing_min_m").to_numpy()
    d = grid.column("size_m").to_numpy()
    return pa.array(shapely.to_wkb(shapely.box(x0, y0, x0 + d, y0 + d)), pa.binary())


def _line(en: np.ndarray) -> pa.Array:
    import shapely

    en = en[np.isfinite(en).all(axis=1)]
    if len(en) < 2:
        return pa.array([None], pa.binary())
    return pa.array([shapely.to_wkb(shapely.linestrings(en))], pa.binary())


def _with_geometry(table: pa.Table, geom: pa.Array, drop: tuple[str, ...] = ()) -> pa.Table:
    cols = [c for c in table.column_names if c not in drop]
    t = table.select(cols)
    return t.append_column(pa.field(GEOM, pa.binary(), metadata={b"ARROW:extension:name": b"geoarrow.wkb"}),
                           geom)


def _write_layer(path: Path, name: str, table: pa.Table, geometry_type: str, crs: str, first: bool,
                 version: str) -> None:
    import pyogrio

    opts = {"VERSION": version} if first else None
    pyogrio.write_arrow(table, path, layer=name, driver="GPKG", geometry_name=GEOM if GEOM in table.column_names
                        else None, geometry_type=geometry_type, crs=crs, append=not first, dataset_options=opts,
                        layer_options={"FID": "fid"})


def _trajectory_table(frames, enu: np.ndarray, kind: str) -> tuple[pa.Table, pa.Array]:
    en = frames.enu_to_projected(enu) if len(enu) else np.zeros((0, 2))
    fin = np.isfinite(en).all(axis=1)
    length = float(np.linalg.norm(np.diff(en[fin], axis=0), axis=1).sum()) if fin.sum() > 1 else 0.0
    t = pa.table({"name": [kind], "poses": pa.array([int(fin.sum())], pa.int64()),
                  "length_m": pa.array([length], pa.float64())})
    return t, _line(en)


ZONE_COLOURS = (("low", "low yield", (215, 48, 39, 255)), ("medium", "medium yield", (254, 224, 139, 255)),
                ("high", "high yield", (26, 152, 80, 255)), ("", "no fruit", (215, 215, 215, 255)))
"""the yield zones' categories (grid.zone): red, yellow, green, and grey for the cells without fruit (null
zone; QGIS's empty-value category takes every other value, null included)"""

ROW_LABEL = Label('"name"', size_pt=9.0, placement=2, distance_mm=1.5)
TREE_LABEL = Label("\"name\" || ' ' || format_number(\"mass_kg\", 1) || ' kg'", size_pt=6.0, distance_mm=0.8)


def _style_row(layer: str, qml: str, sld: str, desc: str, default: bool = True) -> tuple:
    return layer, qml, sld, desc, default


def _styles(b: ExportBundle) -> list[dict]:
    """``layer_styles`` rows: each layer's default style (graduated classes include zero where a feature can
    hold no fruit, so empty cells and fruitless trees are drawn grey), labels on rows and trees."""
    cfg = b.config
    out = []
    apples_cls = quantile_classes(b.apples.column("mass_g").to_numpy(), cfg.classes, cfg.colormap)
    # marker diameter [mm on screen] grows with the fruit radius: 1.2 mm at 30 mm radius, 4.4 mm at 50 mm
    size_expr = 'scale_linear("radius_mm", 30, 50, 1.2, 4.4)'
    out.append(_style_row("apples", graduated_qml("mass_g", apples_cls, "marker", size_expression=size_expr,
                                                  label_unit="g"),
                          graduated_sld("apples", "mass_g", apples_cls, "marker"),
                          "apples: colour by mass, size by radius"))
    labels = {"rows": ROW_LABEL, "trees": TREE_LABEL}
    for layer, kind in (("grid", "fill"), ("rows", "line"), ("trees", "marker")):
        tab = {"grid": b.grid, "rows": b.rows, "trees": b.trees}[layer]
        cls = quantile_classes(tab.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap, zero=True)
        size = {"fill": 0.2, "line": 1.2, "marker": 3.0}[kind]
        outline = (160, 160, 160, 255) if kind == "fill" else (35, 35, 35, 255)
        out.append(_style_row(layer, graduated_qml("mass_kg", cls, kind, size_mm=size, label_unit="kg",
                                                   outline=outline, label=labels.get(layer)),
                              graduated_sld(layer, "mass_kg", cls, kind, size),
                              f"{layer}: graduated colours by mass_kg (grey: no fruit)"))
    if ZONES in _layers_present(b):
        out.append(_style_row(ZONES, categorized_qml("zone", list(ZONE_COLOURS), "fill", outline=(90, 90, 90, 255)),
                              categorized_sld(ZONES, "zone", list(ZONE_COLOURS), "fill"),
                              "yield zones: grid cells classified low / medium / high"))
    if CROP_LOAD in _layers_present(b):
        cls = quantile_classes(b.trees.column("fruit_per_tcsa_cm2").to_numpy(zero_copy_only=False).astype(float),
                               cfg.classes, "PuRd", zero=True)
        out.append(_style_row(CROP_LOAD, graduated_qml("fruit_per_tcsa_cm2", cls, "marker", size_mm=3.2,
                                                       label_unit="fruit/cm²", label=Label(
                                                           "format_number(\"fruit_per_tcsa_cm2\", 1)", 6.0)),
                              graduated_sld(CROP_LOAD, "fruit_per_tcsa_cm2", cls, "marker", 3.2),
                              "crop load: fruit per cm² of trunk cross-sectional area (grey: no fruit)"))
    fused = Symbol("line", (120, 120, 120, 255), 0.4, dashed=True)
    refined = Symbol("line", (31, 119, 180, 255), 0.5)
    out.append(_style_row("trajectory_fused", single_qml(fused), single_sld("trajectory_fused", fused),
                          "fused GNSS-VIO camera trajectory (dashed grey)"))
    out.append(_style_row("trajectory_refined", single_qml(refined), single_sld("trajectory_refined", refined),
                          "refined camera trajectory (blue)"))
    out = [(layer, _aliased(layer, qml), *rest) for layer, qml, *rest in out]
    return layer_style_rows(out, GEOM)


def _aliased(layer: str, qml: str) -> str:
    """The style with the layer's field aliases (name and unit, ``mass_kg [kg]``): units visible in QGIS."""
    aliases = {name: title for name, (title, _) in column_docs(layer).items() if title != name}
    return with_aliases(qml, aliases) if aliases else qml


def _layers_present(b: ExportBundle) -> set[str]:
    """The optional decision layers whose columns the yield tables carry (grid.zone, trees.fruit_per_tcsa_cm2)."""
    out = set()
    if "zone" in b.grid.column_names:
        out.add(ZONES)
    if "fruit_per_tcsa_cm2" in b.trees.column_names:
        out.add(CROP_LOAD)
    return out


def _coverage_metadata(path: Path, band: np.ndarray, nodata: float) -> None:
    """The gridded coverage's no-data, unit and per-tile statistics, written into the extension's tables.

    The GPKG driver fills ``data_null`` only through CreateCopy, and its tile statistics count the no-data
    cells (min -9999); both columns are the extension's own, so they are set here: ``data_null``, ``uom`` kg,
    and each tile's min/max/mean/std_dev over its valid cells (null for a tile with none).
    """
    import sqlite3

    con = sqlite3.connect(path)
    try:
        with con:
            con.execute("UPDATE gpkg_2d_gridded_coverage_ancillary SET data_null = ?, uom = 'kg', field_name = "
                        "'mass_kg', quantity_definition = 'nominal apple mass per grid cell' "
                        "WHERE tile_matrix_set_name = ?", (nodata, RASTER))
            tw, th = con.execute("SELECT tile_width, tile_height FROM gpkg_tile_matrix WHERE table_name = ? "
                                 "ORDER BY zoom_level DESC LIMIT 1", (RASTER,)).fetchone()
            max_zoom = con.execute(f'SELECT MAX(zoom_level) FROM "{RASTER}"').fetchone()[0]
            tiles = con.execute(f'SELECT id, tile_column, tile_row FROM "{RASTER}" WHERE zoom_level = ?',
                                (max_zoom,)).fetchall()
            for tid, col, row in tiles:
                win = band[row * th:(row + 1) * th, col * tw:(col + 1) * tw]
                valid = win[win != nodata].astype(np.float64)
                stats = ((float(valid.min()), float(valid.max()), float(valid.mean()), float(valid.std()))
                         if valid.size else (None, None, None, None))
                con.execute("UPDATE gpkg_2d_gridded_tile_ancillary SET min = ?, max = ?, mean = ?, std_dev = ? "
                            "WHERE tpudt_name = ? AND tpudt_id = ?", (*stats, RASTER, tid))
    finally:
        con.close()


_LAYER_SCHEMA = {"apples": "APPLES", "grid": "GRID", "rows": "ROWS", "trees": "TREES", ZONES: "GRID",
                 CROP_LOAD: "TREES", GRADES: "SIZE_GRADES"}
"""the yield schema whose Column definitions document each layer's attributes"""


def column_docs(layer: str) -> dict[str, tuple[str, str]]:
    """Column -> (title with unit, description with frame) of a layer, from its yield schema (empty if none)."""
    from schemas import yieldmap as ys

    schema = getattr(ys, _LAYER_SCHEMA.get(layer, ""), None)
    if schema is None:
        return {}
    return {c.name: (f"{c.name} [{c.unit}]" if c.unit else c.name, c.doc + (f" (frame {c.frame})" if c.frame else ""))
            for c in schema.columns}


_DATA_COLUMNS_DDL = (
    ("CREATE TABLE IF NOT EXISTS gpkg_data_columns (table_name TEXT NOT NULL, column_name TEXT NOT NULL, name TEXT, "
     "title TEXT, description TEXT, mime_type TEXT, constraint_name TEXT, CONSTRAINT pk_gdc PRIMARY KEY "
     "(table_name, column_name), CONSTRAINT gdc_tn UNIQUE (table_name, name))"),
    ("CREATE TABLE IF NOT EXISTS gpkg_data_column_constraints (constraint_name TEXT NOT NULL, constraint_type TEXT "
     "NOT NULL, value TEXT, min NUMERIC, min_is_inclusive BOOLEAN, max NUMERIC, max_is_inclusive BOOLEAN, "
     "description TEXT, CONSTRAINT gdcc_ntv UNIQUE (constraint_name, constraint_type, value))"),
)
_SCHEMA_EXTENSION = "http://www.geopackage.org/spec/#extension_schema"


def _column_docs(path: Path, layers: list[tuple[str, pa.Table, str | None]]) -> None:
    """Column titles with units and descriptions in ``gpkg_data_columns`` (the GeoPackage schema extension).

    GDAL reads the title as the field's alternative name and QGIS shows it as the column alias, so the unit of
    every attribute is visible in the client (``mass_kg [kg]``). Docs come from the yield schemas; columns the
    schemas do not declare (zones, crop load before their schema lands) get their name as title.
    """
    import sqlite3

    rows = []
    for table, data, _ in layers:
        docs = column_docs(table)
        for name in data.column_names:
            if name != GEOM:
                title, doc = docs.get(name, (name, ""))
                rows.append((table, name, name, title, doc))
    con = sqlite3.connect(path)
    try:
        with con:
            for ddl in _DATA_COLUMNS_DDL:
                con.execute(ddl)
            for t in ("gpkg_data_columns", "gpkg_data_column_constraints"):
                con.execute("INSERT INTO gpkg_extensions (table_name, column_name, extension_name, definition, scope) "
                            "SELECT ?, NULL, 'gpkg_schema', ?, 'read-write' WHERE NOT EXISTS (SELECT 1 FROM "
                            "gpkg_extensions WHERE table_name = ? AND extension_name = 'gpkg_schema')",
                            (t, _SCHEMA_EXTENSION, t))
            con.executemany("INSERT OR REPLACE INTO gpkg_data_columns (table_name, column_name, name, title, "
                            "description) VALUES (?, ?, ?, ?, ?)", rows)
    finally:
        con.close()


def _write_rasters(b: ExportBundle, path: Path, version: str) -> None:
    import rasterio

    cfg = b.config
    gr = grid_raster(b.grid, ("mass_kg",), cfg.nodata)
    crs = f"EPSG:{b.frames.crs_epsg}"
    _, h, w = gr.bands.shape
    common = {"driver": "GPKG", "width": w, "height": h, "crs": crs, "transform": gr.transform,
              "APPEND_SUBDATASET": "YES", "VERSION": version}
    with rasterio.open(path, "w", count=1, dtype="float32", RASTER_TABLE=RASTER,
                       RASTER_IDENTIFIER="mass per cell [kg]",
                       RASTER_DESCRIPTION="nominal apple mass per grid cell; no-data outside the surveyed cells",
                       UOM="kg", FIELD_NAME="mass_kg", QUANTITY_DEFINITION="nominal apple mass per grid cell",
                       **common) as ds:
        ds.write(gr.bands[0], 1)
    _coverage_metadata(path, gr.bands[0], float(cfg.nodata))
    vals = gr.bands[0]
    cls = quantile_classes(vals[gr.surveyed], cfg.classes, cfg.colormap)
    rgba = np.zeros((4, h, w), np.uint8)
    colours = cls.rgba.astype(np.uint8)
    rgba[:] = np.moveaxis(colours[cls.index(vals)], -1, 0)
    zero = gr.surveyed & (vals <= 0)
    rgba[:3, zero] = 240
    rgba[3] = np.where(gr.surveyed, 255, 0)
    with rasterio.open(path, "w", count=4, dtype="uint8", RASTER_TABLE=RASTER_RENDERED, TILE_FORMAT="PNG",
                       RASTER_IDENTIFIER="mass per cell, rendered", **common) as ds:
        ds.write(rgba)


class GeoPackageExporter:
    """``yield_map.gpkg``."""

    filename = "yield_map.gpkg"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        b = bundle
        path = Path(path)
        crs = f"EPSG:{b.frames.crs_epsg}"
        v = b.config.gpkg_version
        a = b.apples
        layers = [
            ("apples", _with_geometry(a, _wkb_points(a.column("easting_m").to_numpy(),
                                                     a.column("northing_m").to_numpy())), "Point"),
            ("grid", _with_geometry(b.grid, _cells(b.grid)), "Polygon"),
            ("rows", _with_geometry(b.rows, pa.array(b.rows.column("geometry_wkb").to_pylist(), pa.binary()),
                                    drop=("geometry_wkb",)), "LineString"),
            ("trees", _with_geometry(b.trees, _wkb_points(b.trees.column("easting_m").to_numpy(),
                                                          b.trees.column("northing_m").to_numpy())), "Point"),
        ]
        present = _layers_present(b)
        if ZONES in present:
            cols = [c for c in ("cell_id", "ix", "iy", "zone", "count", "mass_kg", "kg_per_m2") if c in b.grid.column_names]
            layers.append((ZONES, _with_geometry(b.grid.select(cols), _cells(b.grid)), "Polygon"))
        if CROP_LOAD in present:
            cols = [c for c in ("tree_id", "row_id", "name", "count", "mass_kg", "diameter_mean_mm", "tcsa_cm2",
                                "fruit_per_tcsa_cm2") if c in b.trees.column_names]
            layers.append((CROP_LOAD, _with_geometry(b.trees.select(cols), _wkb_points(
                b.trees.column("easting_m").to_numpy(), b.trees.column("northing_m").to_numpy())), "Point"))
        for name, enu in (("trajectory_fused", b.trajectory_fused_enu), ("trajectory_refined",
                                                                          b.trajectory_refined_enu)):
            t, g = _trajectory_table(b.frames, enu, name)
            layers.append((name, _with_geometry(t, g), "LineString"))
        for i, (name, table, gtype) in enumerate(layers):
            _write_layer(path, name, table, gtype, crs, first=i == 0, version=v)
        if b.size_grades is not None:  # an attribute table: the block's and each row's grade counts and kg
            _write_layer(path, GRADES, b.size_grades, None, None, first=False, version=v)
            layers.append((GRADES, b.size_grades, None))
        _column_docs(path, layers)
        styles = pa.Table.from_pylist(_styles(b))
        _write_layer(path, "layer_styles", styles, None, None, first=False, version=v)
        _write_rasters(b, path, v)
        log.info("export: wrote %s (%d apples, %d cells, %d rows, %d trees)", path.name, a.num_rows,
                 b.grid.num_rows, b.rows.num_rows, b.trees.num_rows)
        return path
