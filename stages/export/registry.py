"""The exporters, keyed by the export stage's output names."""

from __future__ import annotations

from stages.export.base import Exporter
from stages.export.csv_summary import SummaryCsvExporter
from stages.export.geotiff import GeoTiffExporter
from stages.export.gpkg import GeoPackageExporter
from stages.export.kml import KmlExporter, KmzExporter
from stages.export.mot import MotExporter, SeqinfoExporter
from stages.export.ply import PlyExporter
from stages.export.trees_csv import TreesCsvExporter
from stages.export.tum import TumExporter

EXPORTERS: dict[str, Exporter] = {
    "gpkg": GeoPackageExporter(),
    "kml": KmlExporter(),
    "geotiff": GeoTiffExporter(),
    "ply": PlyExporter(),
    "summary_csv": SummaryCsvExporter(),
    "mot": MotExporter(),
    "trees_csv": TreesCsvExporter(),
    "kmz": KmzExporter(),
    "seqinfo": SeqinfoExporter(),
    "tum_fused": TumExporter("trajectory_fused.tum", "frame_poses"),
    "tum_refined": TumExporter("trajectory_refined.tum", "poses_refined"),
}
"""output name -> exporter; every one runs (the stage declares these outputs and the map's map_pdf, map_png)"""
