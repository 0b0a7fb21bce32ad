"""The exporters, keyed by the export stage's output names."""

from __future__ import annotations

from stages.export.base import Exporter
from stages.export.csv_summary import SummaryCsvExporter
from stages.export.geotiff import GeoTiffExporter
from stages.export.gpkg import GeoPackageExporter
from stages.export.kml import KmlExporter
from stages.export.mot import MotExporter
from stages.export.ply import PlyExporter
from stages.export.trees_csv import TreesCsvExporter

EXPORTERS: dict[str, Exporter] = {
    "gpkg": GeoPackageExporter(),
    "kml": KmlExporter(),
    "geotiff": GeoTiffExporter(),
    "ply": PlyExporter(),
    "summary_csv": SummaryCsvExporter(),
    "mot": MotExporter(),
    "trees_csv": TreesCsvExporter(),
}
"""output name -> exporter; every one runs (the stage declares every one as an output)"""
