"""QGIS layer styles (QML) and OGC SLD 1.1 equivalents for the GeoPackage's ``layer_styles`` table.

Two renderers are enough for the deliverables: a *graduated* renderer (one
symbol per value class, optionally with a data-defined marker size) and a
*single symbol* line. The QML is written in the ``<Option type="Map">`` form
that QGIS 3.x reads; the SLD is a list of rules with ``PropertyIsBetween``
filters, for other clients.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from stages.export.colors import Classes

QGIS_VERSION = "3.22.16-Białowieża"


@dataclass(frozen=True)
class Symbol:
    """One symbol: ``kind`` marker/line/fill, colour RGBA 0..255, size or width [mm], outline colour."""

    kind: str
    rgba: tuple[int, int, int, int]
    size_mm: float = 2.0
    outline: tuple[int, int, int, int] = (35, 35, 35, 255)
    dashed: bool = False
    size_expression: str | None = None


def _opt(parent: ET.Element, name: str, value: str, type_: str = "QString") -> None:
    ET.SubElement(parent, "Option", name=name, type=type_, value=value)


def _rgba(c) -> str:
    return ",".join(str(int(v)) for v in c)


def _ddp(parent: ET.Element, size_expression: str | None) -> None:
    ddp = ET.SubElement(parent, "data_defined_properties")
    m = ET.SubElement(ddp, "Option", type="Map")
    _opt(m, "name", "")
    props = ET.SubElement(m, "Option", name="properties", **({"type": "Map"} if size_expression else {}))
    if size_expression:
        p = ET.SubElement(props, "Option", name="size", type="Map")
        _opt(p, "active", "true", "bool")
        _opt(p, "expression", size_expression)
        _opt(p, "type", "3", "int")
    _opt(m, "type", "collection")


def _symbol(parent: ET.Element, name: str, s: Symbol) -> None:
    sym = ET.SubElement(parent, "symbol", name=name, type=s.kind, alpha="1", clip_to_extent="1", force_rhr="0")
    _ddp(sym, None)
    cls = {"marker": "SimpleMarker", "line": "SimpleLine", "fill": "SimpleFill"}[s.kind]
    layer = ET.SubElement(sym, "layer", attrib={"class": cls, "enabled": "1", "locked": "0", "pass": "0"})
    m = ET.SubElement(layer, "Option", type="Map")
    if s.kind == "marker":
        for k, v in (("name", "circle"), ("color", _rgba(s.rgba)), ("outline_color", _rgba(s.outline)),
                     ("outline_style", "solid"), ("outline_width", "0.1"), ("outline_width_unit", "MM"),
                     ("size", f"{s.size_mm:g}"), ("size_unit", "MM"), ("scale_method", "diameter")):
            _opt(m, k, v)
    elif s.kind == "line":
        for k, v in (("line_color", _rgba(s.rgba)), ("line_width", f"{s.size_mm:g}"), ("line_width_unit", "MM"),
                     ("line_style", "dash" if s.dashed else "solid"), ("capstyle", "round"),
                     ("joinstyle", "round")):
            _opt(m, k, v)
    else:
        for k, v in (("color", _rgba(s.rgba)), ("style", "solid"), ("outline_color", _rgba(s.outline)),
                     ("outline_style", "no" if s.outline[3] == 0 else "solid"), ("outline_width", "0.1"),
                     ("outline_width_unit", "MM")):
            _opt(m, k, v)
    _ddp(layer, s.size_expression)


@dataclass(frozen=True)
class Label:
    """Labels of a layer: a QGIS ``expression``, text size [pt], ``placement`` (QGIS: 0 around the point,
    2 parallel to a line) and the distance from the feature [mm]."""

    expression: str
    size_pt: float = 8.0
    placement: int = 0
    distance_mm: float = 1.0


def _qgis_root(label: Label | None = None) -> ET.Element:
    return ET.Element("qgis", version=QGIS_VERSION, styleCategories="AllStyleCategories",
                      labelsEnabled="1" if label else "0")


def _labeling(root: ET.Element, label: Label | None) -> None:
    """A simple labelling: black text with a white buffer, placed ``label.placement``, never hidden by overlap."""
    if label is None:
        return
    lab = ET.SubElement(root, "labeling", type="simple")
    st = ET.SubElement(lab, "settings", calloutType="simple")
    ET.SubElement(st, "text-style", fieldName=label.expression, isExpression="1", fontSize=f"{label.size_pt:g}",
                  fontSizeUnit="Point", textColor="20,20,20,255", fontFamily="Sans Serif", fontWeight="50",
                  namedStyle="Regular", textOpacity="1", multilineHeight="1", allowHtml="0")
    ET.SubElement(st, "text-format", wrapChar="", multilineAlign="3", autoWrapLength="0", plussign="0",
                  formatNumbers="0", decimals="3")
    ET.SubElement(st, "text-buffer", bufferDraw="1", bufferSize="0.7", bufferSizeUnits="MM",
                  bufferColor="255,255,255,255", bufferOpacity="0.85", bufferJoinStyle="128", bufferNoFill="1")
    ET.SubElement(st, "placement", placement=str(label.placement), dist=f"{label.distance_mm:g}", distUnits="MM",
                  placementFlags="10", offsetType="0", quadOffset="4", priority="5", overrunDistance="0",
                  overrunDistanceUnit="MM", repeatDistance="0", centroidWhole="0", fitInPolygonOnly="0")
    ET.SubElement(st, "rendering", obstacle="1", displayAll="1", labelPerPart="0", mergeLines="0",
                  scaleVisibility="0", upsidedownLabels="0", drawLabels="1", limitNumLabels="0",
                  fontLimitPixelSize="0", zIndex="0")


def _tostring(root: ET.Element) -> str:
    ET.indent(root)
    return "<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>\n" + ET.tostring(root, encoding="unicode")


def graduated_qml(attr: str, classes: Classes, kind: str, *, size_mm: float = 2.0,
                  size_expression: str | None = None, label_unit: str = "",
                  outline: tuple[int, int, int, int] = (35, 35, 35, 255), label: Label | None = None) -> str:
    """QML of a graduated-colour renderer on ``attr`` with ``classes`` for ``kind`` marker/line/fill symbols.

    Edges are written with 17 significant digits (a double round-trips), so the extreme values of the data
    stay inside the first and last range; with ``classes.zero`` the first range ``[0, 0]`` draws the
    features without fruit.
    """
    root = _qgis_root(label)
    r = ET.SubElement(root, "renderer-v2", type="graduatedSymbol", attr=attr, graduatedMethod="GraduatedColor",
                      symbollevels="0", forceraster="0", enableorderby="0", referencescale="-1")
    ranges = ET.SubElement(r, "ranges")
    syms = ET.SubElement(r, "symbols")
    for i, text in enumerate(classes.labels(label_unit)):
        lo, hi = float(classes.edges[i]), float(classes.edges[i + 1])
        ET.SubElement(ranges, "range", symbol=str(i), lower=f"{lo:.17g}", upper=f"{hi:.17g}", label=text,
                      render="true")
        _symbol(syms, str(i), Symbol(kind, tuple(int(v) for v in classes.rgba[i]), size_mm, outline,
                                     size_expression=size_expression))
    cm = ET.SubElement(r, "classificationMethod", id="Quantile")
    ET.SubElement(cm, "labelFormat", format="%1 - %2", labelprecision="3", trimtrailingzeroes="1")
    _labeling(root, label)
    ET.SubElement(root, "layerOpacity").text = "1"
    return _tostring(root)


def categorized_qml(attr: str, categories: list[tuple[str, str, tuple[int, int, int, int]]], kind: str, *,
                    size_mm: float = 2.0, outline: tuple[int, int, int, int] = (0, 0, 0, 0),
                    label: Label | None = None) -> str:
    """QML of a categorised renderer on ``attr``: one ``(value, legend text, RGBA)`` per category."""
    root = _qgis_root(label)
    r = ET.SubElement(root, "renderer-v2", type="categorizedSymbol", attr=attr, symbollevels="0", forceraster="0",
                      enableorderby="0", referencescale="-1")
    cats = ET.SubElement(r, "categories")
    syms = ET.SubElement(r, "symbols")
    for i, (value, text, rgba) in enumerate(categories):
        ET.SubElement(cats, "category", symbol=str(i), value=value, label=text, render="true")
        _symbol(syms, str(i), Symbol(kind, rgba, size_mm, outline))
    _labeling(root, label)
    ET.SubElement(root, "layerOpacity").text = "1"
    return _tostring(root)


def single_qml(symbol: Symbol, label: Label | None = None) -> str:
    """QML of a single-symbol renderer."""
    root = _qgis_root(label)
    r = ET.SubElement(root, "renderer-v2", type="singleSymbol", symbollevels="0", forceraster="0",
                      enableorderby="0", referencescale="-1")
    syms = ET.SubElement(r, "symbols")
    _symbol(syms, "0", symbol)
    _labeling(root, label)
    ET.SubElement(root, "layerOpacity").text = "1"
    return _tostring(root)


def categorized_sld(layer: str, attr: str, categories: list[tuple[str, str, tuple[int, int, int, int]]],
                    kind: str, size_mm: float = 2.0) -> str:
    """SLD 1.1 of the categories: one rule per value with a ``PropertyIsEqualTo`` filter."""
    root, fts = _sld_doc(layer)
    for value, text, rgba in categories:
        rule = ET.SubElement(fts, f"{{{_SE}}}Rule")
        ET.SubElement(rule, f"{{{_SE}}}Name").text = text
        eq = ET.SubElement(ET.SubElement(rule, f"{{{_OGC}}}Filter"), f"{{{_OGC}}}PropertyIsEqualTo")
        ET.SubElement(eq, f"{{{_OGC}}}PropertyName").text = attr
        ET.SubElement(eq, f"{{{_OGC}}}Literal").text = value
        _sld_symbolizer(rule, kind, rgba, size_mm)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True)


def with_aliases(qml: str, aliases: dict[str, str]) -> str:
    """``qml`` with field aliases (QGIS shows them as the attribute table's headers and in forms)."""
    doctype, body = qml.split("\n", 1)
    root = ET.fromstring(body)
    el = ET.SubElement(root, "aliases")
    for i, (field, alias) in enumerate(aliases.items()):
        ET.SubElement(el, "alias", field=field, index=str(i), name=alias)
    ET.indent(root)
    return doctype + "\n" + ET.tostring(root, encoding="unicode")


_SLD = "http://www.opengis.net/sld"
_SE = "http://www.opengis.net/se"
_OGC = "http://www.opengis.net/ogc"


def _hex(c) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(v) for v in c[:3]))


def _sld_symbolizer(rule: ET.Element, kind: str, rgba, size_mm: float, dashed: bool = False) -> None:
    px = size_mm * 96.0 / 25.4  # SLD sizes are pixels at 96 dpi
    if kind == "marker":
        ps = ET.SubElement(rule, f"{{{_SE}}}PointSymbolizer")
        g = ET.SubElement(ps, f"{{{_SE}}}Graphic")
        mk = ET.SubElement(g, f"{{{_SE}}}Mark")
        ET.SubElement(mk, f"{{{_SE}}}WellKnownName").text = "circle"
        f = ET.SubElement(mk, f"{{{_SE}}}Fill")
        ET.SubElement(f, f"{{{_SE}}}SvgParameter", name="fill").text = _hex(rgba)
        ET.SubElement(g, f"{{{_SE}}}Size").text = f"{px:.2f}"
    elif kind == "line":
        ls = ET.SubElement(rule, f"{{{_SE}}}LineSymbolizer")
        st = ET.SubElement(ls, f"{{{_SE}}}Stroke")
        ET.SubElement(st, f"{{{_SE}}}SvgParameter", name="stroke").text = _hex(rgba)
        ET.SubElement(st, f"{{{_SE}}}SvgParameter", name="stroke-width").text = f"{px:.2f}"
        if dashed:
            ET.SubElement(st, f"{{{_SE}}}SvgParameter", name="stroke-dasharray").text = "8 4"
    else:
        ps = ET.SubElement(rule, f"{{{_SE}}}PolygonSymbolizer")
        f = ET.SubElement(ps, f"{{{_SE}}}Fill")
        ET.SubElement(f, f"{{{_SE}}}SvgParameter", name="fill").text = _hex(rgba)


def _sld_doc(layer: str) -> tuple[ET.Element, ET.Element]:
    ET.register_namespace("", _SLD)
    ET.register_namespace("se", _SE)
    ET.register_namespace("ogc", _OGC)
    root = ET.Element(f"{{{_SLD}}}StyledLayerDescriptor", version="1.1.0")
    nl = ET.SubElement(root, f"{{{_SLD}}}NamedLayer")
    ET.SubElement(nl, f"{{{_SE}}}Name").text = layer
    us = ET.SubElement(nl, f"{{{_SLD}}}UserStyle")
    ET.SubElement(us, f"{{{_SE}}}Name").text = layer
    fts = ET.SubElement(us, f"{{{_SE}}}FeatureTypeStyle")
    return root, fts


def graduated_sld(layer: str, attr: str, classes: Classes, kind: str, size_mm: float = 2.0) -> str:
    """SLD 1.1 of the same classes: one rule per class with a ``PropertyIsBetween`` filter."""
    root, fts = _sld_doc(layer)
    for i, text in enumerate(classes.labels("")):
        rule = ET.SubElement(fts, f"{{{_SE}}}Rule")
        lo, hi = float(classes.edges[i]), float(classes.edges[i + 1])
        ET.SubElement(rule, f"{{{_SE}}}Name").text = text
        flt = ET.SubElement(rule, f"{{{_OGC}}}Filter")
        if classes.zero and i == 1:  # (0, hi]: zero is the grey class only (SLD draws every matching rule)
            both = ET.SubElement(flt, f"{{{_OGC}}}And")
            for op, v in (("PropertyIsGreaterThan", lo), ("PropertyIsLessThanOrEqualTo", hi)):
                cmp_ = ET.SubElement(both, f"{{{_OGC}}}{op}")
                ET.SubElement(cmp_, f"{{{_OGC}}}PropertyName").text = attr
                ET.SubElement(cmp_, f"{{{_OGC}}}Literal").text = f"{v:.17g}"
            _sld_symbolizer(rule, kind, classes.rgba[i], size_mm)
            continue
        between = ET.SubElement(flt, f"{{{_OGC}}}PropertyIsBetween")
        ET.SubElement(between, f"{{{_OGC}}}PropertyName").text = attr
        ET.SubElement(ET.SubElement(between, f"{{{_OGC}}}LowerBoundary"), f"{{{_OGC}}}Literal").text = f"{lo:.17g}"
        ET.SubElement(ET.SubElement(between, f"{{{_OGC}}}UpperBoundary"), f"{{{_OGC}}}Literal").text = f"{hi:.17g}"
        _sld_symbolizer(rule, kind, classes.rgba[i], size_mm)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True)


def single_sld(layer: str, symbol: Symbol) -> str:
    """SLD 1.1 of a single symbol."""
    root, fts = _sld_doc(layer)
    rule = ET.SubElement(fts, f"{{{_SE}}}Rule")
    ET.SubElement(rule, f"{{{_SE}}}Name").text = layer
    _sld_symbolizer(rule, symbol.kind, symbol.rgba, symbol.size_mm, symbol.dashed)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True)


def layer_style_rows(styles, geometry_column: str = "geom") -> list[dict]:
    """Rows of the GeoPackage's ``layer_styles`` table (the QGIS convention) for ``styles``: tuples ``(layer, qml,
    sld, description)`` or ``(layer, qml, sld, description, default)``; every row stamped with the same time."""
    from datetime import UTC, datetime

    now = datetime.now(UTC).replace(microsecond=0)
    rows = []
    for layer, qml, sld, desc, *default in styles:
        rows.append({"f_table_catalog": "", "f_table_schema": "", "f_table_name": layer,
                     "f_geometry_column": geometry_column, "styleName": layer, "styleQML": qml, "styleSLD": sld,
                     "useAsDefault": default[0] if default else True, "description": desc, "owner": "orchard",
                     "ui": "", "update_time": now})
    return rows
