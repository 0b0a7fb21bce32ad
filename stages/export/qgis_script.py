"""PyQGIS script: store the map's QGIS project in the GeoPackage and render its print layout to PDF and PNG.

Run by :mod:`stages.export.qgis_map` as ``/usr/bin/python3 qgis_script.py SPEC.json`` with
``QT_QPA_PLATFORM=offscreen``: the system's QGIS bindings are not in the project's virtual environment, so
this file imports nothing from the project and is never imported by it. The spec (JSON) holds the
GeoPackage path, the layers (table, title, visible, in drawing order from the top), the layout's texts and
the output paths; the script writes a JSON result (QGIS version, layer validity, errors) to ``spec["result"]``.

Layers take their default styles from the GeoPackage's ``layer_styles`` table. The project is written into
the GeoPackage's ``qgis_projects`` table with relative paths, so it opens wherever the file is copied.
"""

import json
import sys


def _layout(project, spec, layers, visible):
    from qgis.core import (
        QgsLayoutExporter,
        QgsLayoutItemLabel,
        QgsLayoutItemLegend,
        QgsLayoutItemMap,
        QgsLayoutItemPicture,
        QgsLayoutItemScaleBar,
        QgsLayoutPoint,
        QgsLayoutSize,
        QgsLegendStyle,
        QgsPrintLayout,
        QgsRectangle,
        QgsUnitTypes,
    )
    from qgis.PyQt.QtGui import QFont

    mm = QgsUnitTypes.LayoutMillimeters
    layout = QgsPrintLayout(project)
    layout.initializeDefaults()  # one A4 page
    layout.setName(spec["layout_name"])
    page = layout.pageCollection().page(0)
    page.setPageSize("A4", page.Landscape)

    def label(text, x, y, w, h, size, bold=False):
        item = QgsLayoutItemLabel(layout)
        item.setText(text)
        font = QFont("Sans Serif", size)
        font.setBold(bold)
        item.setFont(font)
        item.attemptMove(QgsLayoutPoint(x, y, mm))
        item.attemptResize(QgsLayoutSize(w, h, mm))
        layout.addLayoutItem(item)
        return item

    label(spec["title"], 10, 6, 277, 10, 18, bold=True)
    label(spec["subtitle"], 10, 16, 277, 6, 9)
    m = QgsLayoutItemMap(layout)
    m.attemptMove(QgsLayoutPoint(10, 24, mm))
    m.attemptResize(QgsLayoutSize(200, 178, mm))
    layout.addLayoutItem(m)
    m.setCrs(project.crs())
    m.setLayers(visible)
    m.setKeepLayerSet(True)
    ext = QgsRectangle(visible[0].extent())
    for lyr in visible[1:]:
        ext.combineExtentWith(lyr.extent())
    ext.scale(1.08)
    m.setExtent(ext)  # a new map item has an empty extent, which zoomToExtent cannot scale; this resizes the item
    m.attemptResize(QgsLayoutSize(200, 178, mm))
    m.zoomToExtent(ext)  # keeps the item's size, widens the extent to its aspect
    m.setFrameEnabled(True)

    legend = QgsLayoutItemLegend(layout)
    legend.setTitle("Legend")
    legend.setLinkedMap(m)
    legend.setAutoUpdateModel(False)
    root = legend.model().rootGroup()
    root.clear()
    for lyr in visible:
        root.addLayer(lyr)
    for style, size in ((QgsLegendStyle.Title, 11), (QgsLegendStyle.Group, 9), (QgsLegendStyle.Subgroup, 8),
                        (QgsLegendStyle.SymbolLabel, 7)):
        legend.rstyle(style).setFont(QFont("Sans Serif", size))
    legend.setSymbolHeight(3.0)
    legend.attemptMove(QgsLayoutPoint(215, 62, mm))
    layout.addLayoutItem(legend)
    legend.adjustBoxSize()

    bar = QgsLayoutItemScaleBar(layout)
    bar.setStyle("Single Box")
    bar.setLinkedMap(m)
    bar.applyDefaultSize(QgsUnitTypes.DistanceMeters)
    bar.setUnitLabel("m")
    bar.attemptMove(QgsLayoutPoint(14, 188, mm))
    layout.addLayoutItem(bar)

    north = QgsLayoutItemPicture(layout)
    north.setPicturePath(":/images/north_arrows/layout_default_north_arrow.svg")
    north.setLinkedMap(m)
    north.attemptMove(QgsLayoutPoint(192, 27, mm))
    north.attemptResize(QgsLayoutSize(14, 20, mm))
    layout.addLayoutItem(north)

    label(spec["totals"], 215, 24, 72, 36, 8)
    project.layoutManager().addLayout(layout)

    exporter = QgsLayoutExporter(layout)
    pdf = exporter.exportToPdf(spec["pdf"], QgsLayoutExporter.PdfExportSettings())
    img = QgsLayoutExporter.ImageExportSettings()
    img.dpi = spec["dpi"]
    png = exporter.exportToImage(spec["png"], img)
    return {"pdf": pdf == QgsLayoutExporter.Success, "png": png == QgsLayoutExporter.Success,
            "layout_items": len(layout.items())}


def main(spec_path):
    from qgis.core import (
        Qgis,
        QgsApplication,
        QgsCoordinateReferenceSystem,
        QgsProject,
        QgsVectorLayer,
    )

    with open(spec_path) as fh:
        spec = json.load(fh)
    app = QgsApplication([], False)
    app.initQgis()
    result = {"qgis_version": Qgis.QGIS_VERSION, "layers": {}, "errors": []}
    project = QgsProject.instance()
    project.setTitle(spec["title"])
    project.setCrs(QgsCoordinateReferenceSystem(f"EPSG:{spec['epsg']}"))
    project.writeEntry("Paths", "/Absolute", False)
    layers, visible = [], []
    root = project.layerTreeRoot()
    for entry in spec["layers"]:  # top first
        lyr = QgsVectorLayer(f"{spec['gpkg']}|layername={entry['table']}", entry["title"], "ogr")
        result["layers"][entry["table"]] = {"valid": lyr.isValid(), "features": lyr.featureCount()}
        if not lyr.isValid():
            result["errors"].append(f"layer {entry['table']} is not valid")
            continue
        project.addMapLayer(lyr, False)
        node = root.addLayer(lyr)
        node.setItemVisibilityChecked(entry["visible"])
        node.setExpanded(entry["visible"])
        layers.append(lyr)
        if entry["visible"]:
            visible.append(lyr)
    result["layout"] = _layout(project, spec, layers, visible) if visible else {}
    uri = f"geopackage:{spec['gpkg']}?projectName={spec['project_name']}"
    result["project_written"] = bool(project.write(uri))
    with open(spec["result"], "w") as fh:
        json.dump(result, fh)
    project.clear()
    del layers, visible
    app.exitQgis()


if __name__ == "__main__":
    main(sys.argv[1])
