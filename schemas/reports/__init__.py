"""Pydantic models of the pipeline's JSON reports, one module per report; validated on write and read.

Modules: :mod:`.georef` (``georef.json``), :mod:`.yield_summary`, :mod:`.refine`, :mod:`.ingest`,
:mod:`.detect`, :mod:`.track`, :mod:`.triangulate` (the ``*_report.json`` documents); shared sections
in :mod:`.common`; the base class and validation in :mod:`.base`.
"""

from schemas.reports.detect import DetectReport
from schemas.reports.georef import GeorefReport
from schemas.reports.ingest import IngestReport
from schemas.reports.refine import RefineReport
from schemas.reports.track import TrackReport
from schemas.reports.triangulate import TriangulateReport
from schemas.reports.yield_summary import YieldSummary

__all__ = ["DetectReport", "GeorefReport", "IngestReport", "RefineReport", "TrackReport", "TriangulateReport",
           "YieldSummary"]
