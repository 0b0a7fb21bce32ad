"""The ``placerec.json`` report: keyframes, descriptor, index and (with a reference run) the query."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.reports.base import Report, Section


class IndexInfo(Section):
    """The FAISS index written beside the descriptors."""

    kind: Literal["flat", "ivfpq"] = Field(description="flat L2, or inverted lists with product quantisation")
    entries: int = Field(ge=0, description="vectors in the index (one per keyframe)")
    dim: int = Field(ge=1, description="length of each key vector")
    file: str = Field(description="file name of the index artifact")


class QueryInfo(Section):
    """The cross-run query against ``reference_run``'s index."""

    reference_run: str = Field(description="run whose index was searched")
    reference_entries: int = Field(ge=0, description="keyframes in the reference index")
    queries: int = Field(ge=0, description="keyframes of this run queried")
    top_k: int = Field(ge=1, description="candidates kept per query")
    ms_per_query: float = Field(ge=0, description="search + re-ranking wall time per query keyframe [ms]")


class PlacerecReport(Report):
    """What the placerec stage did, or why it had nothing to do."""

    descriptor: Literal["scan_context", "scdce3d", "mean_pool"] = Field(description="placerec.descriptor")
    skipped: str | None = Field(None, description="why no keyframe was described (null: it ran)")
    scans: int = Field(ge=0, description="LiDAR scans in the run")
    keyframes: int = Field(ge=0, description="scans kept as keyframes")
    keyframe_spacing_m: float = Field(gt=0, description="travel between keyframes [m]")
    segments: int = Field(ge=0, description="straight row passes found in the trajectory")
    ms_per_scan: float = Field(ge=0, description="descriptor wall time per keyframe scan, reading the scan excluded [ms]")
    index: IndexInfo
    query: QueryInfo | None = Field(None, description="the cross-run query (null without reference_run)")
