"""KML 2.2 deliverables ``yield_map.kml`` and ``yield_map.kmz`` (EPSG:4326) for Google Earth and other viewers.

Folders ``apples`` (points coloured by mass class), ``grid`` (cells coloured
by kg), ``rows``, ``trees`` and ``trajectory`` (fused and refined lines); the
run's summary is the document description. Every folder's attributes are typed
by a ``Schema`` (``SimpleField`` int/double/string) and written as
``SchemaData``, so clients read numbers as numbers. Names are readable: a cell
is ``cell <column>-<row>`` counted from the grid's south-west corner, not its
16-digit id. Nothing loads from the internet: the KMZ carries its point icon
and a legend (a ``ScreenOverlay``) inside the archive; the plain KML has no
icon reference (viewers draw their default marker in the class colour) and no
legend. Elements follow the order of the OGC KML 2.2 schema; every text and
attribute passes :func:`stages.export.sanitise.xml_text`, so a layout name
with control characters still gives a well-formed file. Coordinates are
``longitude,latitude[,height]`` in degrees and metres.
"""

from __future__ import annotations

import io
import logging
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.reports.yield_summary import YieldSummary
from stages.export.base import ExportBundle
from stages.export.colors import Classes, quantile_classes
from stages.export.sanitise import xml_text

log = logging.getLogger(__name__)

KML_NS = "http://www.opengis.net/kml/2.2"
ICON_HREF = "files/dot.png"
LEGEND_HREF = "files/legend.png"
_ZIP_DATE = (2020, 1, 1, 0, 0, 0)
"""a fixed time stamp for the archive's members, so equal maps give equal KMZ bytes"""


def _k(tag: str) -> str:
    return f"{{{KML_NS}}}{tag}"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib) -> ET.Element:
    e = ET.SubElement(parent, _k(tag), {k: xml_text(v) for k, v in attrib.items()})
    if text is not None:
        e.text = xml_text(text)
    return e


def kml_color(rgba) -> str:
    """KML colour ``aabbggrr`` (hex) of an RGBA 0..255 colour."""
    r, g, b, a = (int(v) for v in rgba)
    return f"{a:02x}{b:02x}{g:02x}{r:02x}"


def _coords(lonlat: np.ndarray, h: np.ndarray | None = None) -> str:
    if h is None:
        return " ".join(f"{lo:.8f},{la:.8f}" for lo, la in lonlat)
    return " ".join(f"{lo:.8f},{la:.8f},{z:.3f}" for (lo, la), z in zip(lonlat, h))


_INT32 = (-(2 ** 31), 2 ** 31 - 1)


def _field_type(col: pa.ChunkedArray) -> str:
    """The KML SimpleField type of a column: int (32-bit values only), double, bool or string."""
    t = col.type
    if pa.types.is_integer(t):
        lo, hi = pc.min(col).as_py(), pc.max(col).as_py()
        fits = lo is None or (_INT32[0] <= lo and hi <= _INT32[1])
        return "int" if fits else "string"
    if pa.types.is_floating(t):
        return "double"
    if pa.types.is_boolean(t):
        return "bool"
    return "string"


def _schema(doc: ET.Element, sid: str, table: pa.Table, units: dict[str, str]) -> dict[str, str]:
    """A ``Schema`` element typing ``table``'s columns (display names carry the units); name -> type."""
    sch = _sub(doc, "Schema", name=sid, id=f"{sid}_fields")  # ids are unique across styles and schemas
    types = {}
    for name in table.column_names:
        types[name] = _field_type(table.column(name))
        f = _sub(sch, "SimpleField", type=types[name], name=name)
        unit = units.get(name, "")
        _sub(f, "displayName", f"{name} [{unit}]" if unit else name)
    return types


def _value(v, kind: str) -> str:
    if kind == "double":
        return f"{v:.6g}"
    if kind == "bool":
        return "1" if v else "0"
    return str(v)


def _extended(pm: ET.Element, sid: str, record: dict, types: dict[str, str]) -> None:
    """``SchemaData`` of one record; a null or NaN value is left out (a typed field cannot hold an empty string)."""
    sd = _sub(_sub(pm, "ExtendedData"), "SchemaData", schemaUrl=f"#{sid}_fields")
    for k, v in record.items():
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            continue
        _sub(sd, "SimpleData", _value(v, types[k]), name=k)


def _styles(doc: ET.Element, prefix: str, classes: Classes, kind: str, icon: str | None) -> None:
    for i in range(classes.n):
        st = _sub(doc, "Style", id=f"{prefix}{i}")
        col = kml_color(classes.rgba[i])
        if kind == "point":
            ic = _sub(st, "IconStyle")
            _sub(ic, "color", col)
            _sub(ic, "scale", "0.5")
            if icon:
                _sub(_sub(ic, "Icon"), "href", icon)
            _sub(_sub(st, "LabelStyle"), "scale", "0")
        else:
            ls = _sub(st, "LineStyle")
            _sub(ls, "color", "ff9f9f9f")
            _sub(ls, "width", "0.5")
            ps = _sub(st, "PolyStyle")
            _sub(ps, "color", kml_color((*classes.rgba[i][:3], 200)))


def _line_style(doc: ET.Element, sid: str, rgba, width: float) -> None:
    st = _sub(doc, "Style", id=sid)
    ls = _sub(st, "LineStyle")
    _sub(ls, "color", kml_color(rgba))
    _sub(ls, "width", f"{width:g}")


def summary_text(summary: YieldSummary) -> str:
    """Plain-text summary of the yield for descriptions (count, mass with interval, density, grid, CRS)."""
    m, d = summary.mass_kg, summary.density_kg_m3
    nominal, lo, hi = (float("nan") if v is None else v for v in (m.nominal, *m.interval))
    lines = [f"Apples: {summary.count}",
             (f"Mass: {nominal:.1f} kg (interval {lo:.1f} - {hi:.1f} kg, "
              f"{100 * m.level:.0f}% measurement x density {d.min:.0f}-{d.max:.0f} kg/m3)"),
             (f"Nominal density: {d.nominal:.1f} kg/m3 (reference fruit "
              f"{100 * d.reference_diameter_m:.1f} cm, {1000 * d.reference_mass_kg:.0f} g)"),
             f"Grid: {summary.grid.size_m} m cells in EPSG:{summary.crs_epsg}",
             f"Rows: {summary.rows.count} ({summary.rows.source}), trees: {summary.trees.count}"]
    return "\n".join(lines)


def _placemark(folder: ET.Element, name: str, style: str, sid: str, record: dict,
               types: dict[str, str]) -> ET.Element:
    pm = _sub(folder, "Placemark")
    _sub(pm, "name", name)
    _sub(pm, "styleUrl", f"#{style}")
    _extended(pm, sid, record, types)
    return pm


def _present(table: pa.Table, cols: tuple[str, ...]) -> pa.Table:
    return table.select([c for c in cols if c in table.column_names])


APPLE_FIELDS = ("apple_id", "radius_mm", "diameter_mm", "grade", "mass_g", "mass_lo_g", "mass_hi_g", "n_obs",
                "row_id", "tree_id")
CELL_FIELDS = ("column", "row", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg", "kg_per_m2", "zone", "cell_id")
ROW_FIELDS = ("row_id", "name", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg", "length_m", "kg_per_m")
TREE_FIELDS = ("tree_id", "row_id", "name", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg", "diameter_mean_mm",
               "tcsa_cm2", "fruit_per_tcsa_cm2")
"""attributes written per folder, when the yield tables carry them (the size and crop-load columns are optional)"""


def _units() -> dict[str, str]:
    from schemas import yieldmap as ys

    out = {"column": "", "row": ""}
    for schema in (ys.APPLES, ys.GRID, ys.ROWS, ys.TREES):
        out.update({c.name: c.unit for c in schema.columns if c.unit})
    out.setdefault("diameter_mm", "mm")
    out.setdefault("diameter_mean_mm", "mm")
    out.setdefault("tcsa_cm2", "cm^2")
    out.setdefault("fruit_per_tcsa_cm2", "1/cm^2")
    return out


def _cell_table(grid: pa.Table) -> pa.Table:
    """The grid with ``column``/``row`` numbers (1-based from the south-west cell) and the id as text."""
    ix, iy = grid.column("ix").to_numpy(), grid.column("iy").to_numpy()
    col = ix - (ix.min() if len(ix) else 0) + 1
    row = iy - (iy.min() if len(iy) else 0) + 1
    t = grid.append_column("column", pa.array(col, pa.int32())).append_column("row", pa.array(row, pa.int32()))
    return t.set_column(t.column_names.index("cell_id"), "cell_id", pc.cast(t.column("cell_id"), pa.string()))


def _legend_overlay(doc: ET.Element) -> None:
    # in a folder of its own: a Document holding a non-container feature is read by GDAL's LIBKML driver as a
    # layer itself, which then takes the Schemas away from the folders
    folder = _sub(doc, "Folder")
    _sub(folder, "name", "legend")
    ov = _sub(folder, "ScreenOverlay")
    _sub(ov, "name", "Legend")
    _sub(_sub(ov, "Icon"), "href", LEGEND_HREF)
    _sub(ov, "overlayXY", x="0", y="0", xunits="fraction", yunits="fraction")
    _sub(ov, "screenXY", x="0.01", y="0.06", xunits="fraction", yunits="fraction")
    _sub(ov, "size", x="0", y="0", xunits="pixels", yunits="pixels")


def kml_classes(b: ExportBundle) -> dict[str, Classes]:
    """The colour classes of the KML's apples [g], cells [kg] and trees [kg] (cells and trees with a zero class)."""
    cfg, grid = b.config, b.grid
    if cfg.kml_cells == "with_apples":
        grid = grid.filter(pc.greater(grid.column("count"), 0))
    return {"apples": quantile_classes(b.apples.column("mass_g").to_numpy(), cfg.classes, cfg.colormap),
            "grid": quantile_classes(grid.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap, zero=True),
            "trees": quantile_classes(b.trees.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap, zero=True)}


def build_kml(b: ExportBundle, title: str, kmz: bool = False) -> ET.ElementTree:
    """The KML document of the bundle; ``kmz``: with the archive's icon and the legend overlay."""
    ET.register_namespace("", KML_NS)
    cfg = b.config
    root = ET.Element(_k("kml"))
    doc = _sub(root, "Document")
    _sub(doc, "name", title)
    _sub(doc, "open", "1")
    _sub(doc, "description", summary_text(b.summary))
    a = b.apples
    grid = _cell_table(b.grid)
    if cfg.kml_cells == "with_apples":
        grid = grid.filter(pc.greater(grid.column("count"), 0))
    cls = kml_classes(b)
    icon = ICON_HREF if kmz else None
    _styles(doc, "apple", cls["apples"], "point", icon)
    _styles(doc, "cell", cls["grid"], "polygon", icon)
    _line_style(doc, "row", (60, 140, 60, 255), 2)
    _line_style(doc, "fused", (128, 128, 128, 255), 1.5)
    _line_style(doc, "refined", (31, 119, 180, 255), 2)
    _styles(doc, "tree", cls["trees"], "point", icon)
    units = _units()
    tables = {"apple": _present(a, APPLE_FIELDS), "cell": _present(grid, CELL_FIELDS),
              "row": _present(b.rows, ROW_FIELDS), "tree": _present(b.trees, TREE_FIELDS),
              "trajectory": pa.table({"poses": pa.array([0], pa.int32())})}
    types = {sid: _schema(doc, sid, t, units) for sid, t in tables.items()}
    if kmz:
        _legend_overlay(doc)

    f = _sub(doc, "Folder")
    _sub(f, "name", "apples")
    k = cls["apples"].index(a.column("mass_g").to_numpy())
    lon, lat, alt = (a.column(c).to_numpy() for c in ("longitude_deg", "latitude_deg", "altitude_m"))
    for i, rec in enumerate(tables["apple"].to_pylist()):
        pm = _placemark(f, f"apple {rec['apple_id']}", f"apple{k[i]}", "apple", rec, types["apple"])
        _sub(_sub(pm, "Point"), "coordinates", f"{lon[i]:.8f},{lat[i]:.8f},{alt[i]:.3f}")

    f = _sub(doc, "Folder")
    _sub(f, "name", "grid")
    if grid.num_rows:
        x0, y0, d = (grid.column(c).to_numpy() for c in ("easting_min_m", "northing_min_m", "size_m"))
        corners_e = np.stack([x0, x0 + d, x0 + d, x0, x0], 1)
        corners_n = np.stack([y0, y0, y0 + d, y0 + d, y0], 1)
        ll = b.frames.projected_to_wgs84(corners_e.ravel(), corners_n.ravel()).reshape(-1, 5, 2)
        k = cls["grid"].index(grid.column("mass_kg").to_numpy())
        for i, rec in enumerate(tables["cell"].to_pylist()):
            pm = _placemark(f, f"cell {rec['column']}-{rec['row']}: {rec['mass_kg']:.2f} kg", f"cell{k[i]}", "cell",
                            rec, types["cell"])
            ring = _sub(_sub(_sub(pm, "Polygon"), "outerBoundaryIs"), "LinearRing")
            _sub(ring, "coordinates", _coords(ll[i][:, ::-1]))

    f = _sub(doc, "Folder")
    _sub(f, "name", "rows")
    import shapely

    for rec, wkb in zip(tables["row"].to_pylist(), b.rows.column("geometry_wkb").to_pylist()):
        en = shapely.get_coordinates(shapely.from_wkb(wkb))
        ll = b.frames.projected_to_wgs84(en[:, 0], en[:, 1])
        pm = _placemark(f, str(rec["name"]), "row", "row", rec, types["row"])
        _sub(_sub(pm, "LineString"), "coordinates", _coords(ll[:, ::-1]))

    f = _sub(doc, "Folder")
    _sub(f, "name", "trees")
    k = cls["trees"].index(b.trees.column("mass_kg").to_numpy())
    lon, lat = b.trees.column("longitude_deg").to_numpy(), b.trees.column("latitude_deg").to_numpy()
    for i, rec in enumerate(tables["tree"].to_pylist()):
        pm = _placemark(f, f"tree {rec['name']}", f"tree{k[i]}", "tree", rec, types["tree"])
        _sub(_sub(pm, "Point"), "coordinates", f"{lon[i]:.8f},{lat[i]:.8f}")

    f = _sub(doc, "Folder")
    _sub(f, "name", "trajectory")
    for name, style, enu in (("fused trajectory", "fused", b.trajectory_fused_enu),
                             ("refined trajectory", "refined", b.trajectory_refined_enu)):
        enu = enu[np.isfinite(enu).all(axis=1)]
        if len(enu) < 2:
            continue
        g = b.frames.enu_to_wgs84(enu)
        pm = _placemark(f, name, style, "trajectory", {"poses": len(enu)}, types["trajectory"])
        ls = _sub(pm, "LineString")
        _sub(ls, "coordinates", _coords(g[:, [1, 0]]))
    ET.indent(root, space=" ")
    return ET.ElementTree(root)


def _xml_bytes(tree: ET.ElementTree) -> bytes:
    buf = io.BytesIO()
    tree.write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()


class KmlExporter:
    """``yield_map.kml``."""

    filename = "yield_map.kml"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        Path(path).write_bytes(_xml_bytes(build_kml(bundle, "Orchard yield map")))
        log.info("export: wrote %s", Path(path).name)
        return Path(path)


class KmzExporter:
    """``yield_map.kmz``: ``doc.kml`` first (viewers open the first KML member), then the icon and the legend."""

    filename = "yield_map.kmz"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        from stages.export.kml_images import dot_icon_png, legend_png

        members = [("doc.kml", _xml_bytes(build_kml(bundle, "Orchard yield map", kmz=True))),
                   (ICON_HREF, dot_icon_png()), (LEGEND_HREF, legend_png(kml_classes(bundle)))]
        with zipfile.ZipFile(path, "w") as zf:
            for name, data in members:
                info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16  # rw-r--r-- when unpacked
                zf.writestr(info, data)
        log.info("export: wrote %s (%d members)", Path(path).name, len(members))
        return Path(path)
