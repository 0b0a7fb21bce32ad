"""KML 2.2 deliverable ``yield_map.kml`` (EPSG:4326) for Google Earth and other viewers.

Folders ``apples`` (points coloured by mass class), ``grid`` (cells coloured
by kg), ``rows``, ``trees`` and ``trajectory`` (fused and refined lines); the
run's summary is the document description. Elements follow the order of the
OGC KML 2.2 schema; ElementTree escapes every name and attribute value.
Coordinates are ``longitude,latitude[,height]`` in degrees and metres.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas.reports.yield_summary import YieldSummary
from stages.export.base import ExportBundle
from stages.export.colors import Classes, quantile_classes

log = logging.getLogger(__name__)

KML_NS = "http://www.opengis.net/kml/2.2"
_ICON = "http://maps.google.com/mapfiles/kml/shapes/shaded_dot.png"


def _k(tag: str) -> str:
    return f"{{{KML_NS}}}{tag}"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib) -> ET.Element:
    e = ET.SubElement(parent, _k(tag), attrib)
    if text is not None:
        e.text = text
    return e


def kml_color(rgba) -> str:
    """KML colour ``aabbggrr`` (hex) of an RGBA 0..255 colour."""
    r, g, b, a = (int(v) for v in rgba)
    return f"{a:02x}{b:02x}{g:02x}{r:02x}"


def _coords(lonlat: np.ndarray, h: np.ndarray | None = None) -> str:
    if h is None:
        return " ".join(f"{lo:.8f},{la:.8f}" for lo, la in lonlat)
    return " ".join(f"{lo:.8f},{la:.8f},{z:.3f}" for (lo, la), z in zip(lonlat, h))


def _extended(pm: ET.Element, record: dict) -> None:
    ed = _sub(pm, "ExtendedData")
    for k, v in record.items():
        d = _sub(ed, "Data", name=k)
        _sub(d, "value", "" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)))


def _styles(doc: ET.Element, prefix: str, classes: Classes, kind: str) -> None:
    for i in range(classes.n):
        st = _sub(doc, "Style", id=f"{prefix}{i}")
        col = kml_color(classes.rgba[i])
        if kind == "point":
            ic = _sub(st, "IconStyle")
            _sub(ic, "color", col)
            _sub(ic, "scale", "0.4")
            _sub(_sub(ic, "Icon"), "href", _ICON)
            _sub(_sub(st, "LabelStyle"), "scale", "0")
        else:
            _sub(_sub(st, "LineStyle"), "width", "0")
            ps = _sub(st, "PolyStyle")
            _sub(ps, "color", kml_color((*classes.rgba[i][:3], 200)))
            _sub(ps, "outline", "0")


def _line_style(doc: ET.Element, sid: str, rgba, width: float) -> None:
    ls = _sub(_sub(doc, "Style", id=sid), "LineStyle")
    _sub(ls, "color", kml_color(rgba))
    _sub(ls, "width", f"{width:g}")


def summary_text(summary: YieldSummary) -> str:
    """Plain-text summary of the yield for descriptions (count, mass with interval, density, grid, CRS)."""
    m, d = summary.mass_kg, summary.density_kg_m3
    nominal, lo, hi = (float("nan") if v is None else v for v in (m.nominal, *m.interval))
    lines = [f"Apples: {summary.count}",
             f"Mass: {nominal:.1f} kg (interval {lo:.1f} - {hi:.1f} kg, "
             f"{100 * m.level:.0f}% measurement x density {d.min:.0f}-{d.max:.0f} kg/m3)",
             f"Nominal density: {d.nominal:.1f} kg/m3 (reference fruit "
             f"{100 * d.reference_diameter_m:.1f} cm, {1000 * d.reference_mass_kg:.0f} g)",
             f"Grid: {summary.grid.size_m} m cells in EPSG:{summary.crs_epsg}",
             f"Rows: {summary.rows.count} ({summary.rows.source}), trees: {summary.trees.count}"]
    return "\n".join(lines)


def _placemark(folder: ET.Element, name: str, style: str, record: dict) -> ET.Element:
    pm = _sub(folder, "Placemark")
    _sub(pm, "name", name)
    _sub(pm, "styleUrl", f"#{style}")
    _extended(pm, record)
    return pm


def _records(table: pa.Table, cols: tuple[str, ...]) -> list[dict]:
    return table.select(list(cols)).to_pylist()


def build_kml(b: ExportBundle, title: str) -> ET.ElementTree:
    """The KML document of the bundle."""
    ET.register_namespace("", KML_NS)
    cfg = b.config
    root = ET.Element(_k("kml"))
    doc = _sub(root, "Document")
    _sub(doc, "name", title)
    _sub(doc, "open", "1")
    _sub(doc, "description", summary_text(b.summary))
    a, grid = b.apples, b.grid
    if cfg.kml_cells == "with_apples":
        grid = grid.filter(pa.compute.greater(grid.column("count"), 0))
    a_cls = quantile_classes(a.column("mass_g").to_numpy(), cfg.classes, cfg.colormap)
    g_cls = quantile_classes(grid.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap)
    _styles(doc, "apple", a_cls, "point")
    _styles(doc, "cell", g_cls, "polygon")
    _line_style(doc, "row", (60, 140, 60, 255), 2)
    _line_style(doc, "fused", (128, 128, 128, 255), 1.5)
    _line_style(doc, "refined", (31, 119, 180, 255), 2)
    t_cls = quantile_classes(b.trees.column("mass_kg").to_numpy(), cfg.classes, cfg.colormap)
    _styles(doc, "tree", t_cls, "point")

    f = _sub(doc, "Folder")
    _sub(f, "name", "apples")
    k = a_cls.index(a.column("mass_g").to_numpy())
    recs = _records(a, ("apple_id", "radius_mm", "mass_g", "mass_lo_g", "mass_hi_g", "n_obs", "row_id", "tree_id"))
    lon, lat, alt = (a.column(c).to_numpy() for c in ("longitude_deg", "latitude_deg", "altitude_m"))
    for i, rec in enumerate(recs):
        pm = _placemark(f, f"apple {rec['apple_id']}", f"apple{k[i]}", rec)
        _sub(_sub(pm, "Point"), "coordinates", f"{lon[i]:.8f},{lat[i]:.8f},{alt[i]:.3f}")

    f = _sub(doc, "Folder")
    _sub(f, "name", "grid")
    if grid.num_rows:
        x0, y0, d = (grid.column(c).to_numpy() for c in ("easting_min_m", "northing_min_m", "size_m"))
        corners_e = np.stack([x0, x0 + d, x0 + d, x0, x0], 1)
        corners_n = np.stack([y0, y0, y0 + d, y0 + d, y0], 1)
        ll = b.frames.projected_to_wgs84(corners_e.ravel(), corners_n.ravel()).reshape(-1, 5, 2)
        k = g_cls.index(grid.column("mass_kg").to_numpy())
        recs = _records(grid, ("cell_id", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg", "kg_per_m2"))
        for i, rec in enumerate(recs):
            pm = _placemark(f, f"cell {rec['cell_id']}", f"cell{k[i]}", rec)
            ring = _sub(_sub(_sub(pm, "Polygon"), "outerBoundaryIs"), "LinearRing")
            _sub(ring, "coordinates", _coords(ll[i][:, ::-1]))

    f = _sub(doc, "Folder")
    _sub(f, "name", "rows")
    import shapely

    for rec, wkb in zip(_records(b.rows, ("row_id", "name", "count", "mass_kg", "mass_lo_kg", "mass_hi_kg",
                                          "length_m")), b.rows.column("geometry_wkb").to_pylist()):
        en = shapely.get_coordinates(shapely.from_wkb(wkb))
        ll = b.frames.projected_to_wgs84(en[:, 0], en[:, 1])
        pm = _placemark(f, str(rec["name"]), "row", rec)
        _sub(_sub(pm, "LineString"), "coordinates", _coords(ll[:, ::-1]))

    f = _sub(doc, "Folder")
    _sub(f, "name", "trees")
    k = t_cls.index(b.trees.column("mass_kg").to_numpy())
    lon, lat = b.trees.column("longitude_deg").to_numpy(), b.trees.column("latitude_deg").to_numpy()
    for i, rec in enumerate(_records(b.trees, ("tree_id", "row_id", "name", "count", "mass_kg", "mass_lo_kg",
                                               "mass_hi_kg"))):
        pm = _placemark(f, f"tree {rec['name']}", f"tree{k[i]}", rec)
        _sub(_sub(pm, "Point"), "coordinates", f"{lon[i]:.8f},{lat[i]:.8f}")

    f = _sub(doc, "Folder")
    _sub(f, "name", "trajectory")
    for name, style, enu in (("fused trajectory", "fused", b.trajectory_fused_enu),
                             ("refined trajectory", "refined", b.trajectory_refined_enu)):
        enu = enu[np.isfinite(enu).all(axis=1)]
        if len(enu) < 2:
            continue
        g = b.frames.enu_to_wgs84(enu)
        pm = _placemark(f, name, style, {"poses": len(enu)})
        ls = _sub(pm, "LineString")
        _sub(ls, "coordinates", _coords(g[:, [1, 0]]))
    ET.indent(root, space=" ")
    return ET.ElementTree(root)


class KmlExporter:
    """``yield_map.kml``."""

    filename = "yield_map.kml"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        tree = build_kml(bundle, "Orchard yield map")
        tree.write(path, encoding="UTF-8", xml_declaration=True)
        log.info("export: wrote %s", Path(path).name)
        return Path(path)
