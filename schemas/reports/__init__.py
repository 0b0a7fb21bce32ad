"""Pydantic models of the pipeline's JSON reports, one module per report; validated on write and read.

Modules: :mod:`.georef` (``georef.json``), :mod:`.yield_summary`, :mod:`.refine`, :mod:`.ingest`,
:mod:`.detect`, :mod:`.track`, :mod:`.triangulate` (the ``*_report.json`` documents); shared sections
in :mod:`.common`; the base class and validation in :mod:`.base`. Import a report from its module
(the package imports none, so loading the DAG builds no model until a report is written or read).
"""
