"""The ``triangulate_report.json`` report: what became of every track and observation, and every merge."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section


class Quantiles(Section):
    """Median and 10th/90th percentiles of the accepted landmarks (absent when none)."""

    median: float | None = None
    p10: float | None = None
    p90: float | None = None


class AcceptedStats(Section):
    max_parallax_deg: Quantiles
    median_reproj_px: Quantiles
    range_m: Quantiles


class ObservationCounts(Section):
    rows: int = Field(description="rows of the observations table")
    inliers: int


class Merge(Section):
    """Tracks on one apple folded into one landmark (or refused, with the reason)."""

    kept: int = Field(description="track id that keeps the landmark")
    merged: list[int] = Field(description="track ids folded into it")
    spread_m: float = Field(description="spread of the cluster's centres [m]")
    reason: str | None = Field(None, description="refused merges: the reject reason of the joint fit")


class TriangulateReport(Report):
    """``triangulate_report.json``."""

    tracks: int
    accepted: int
    merged: int
    rejected: dict[str, int] = Field(description="tracks per reject reason, every reason listed")
    all_rejected: bool
    observations_dropped: dict[str, int] = Field(description="observation rows dropped per cause")
    observations: ObservationCounts
    accepted_stats: AcceptedStats
    merges: list[Merge]
    merges_refused: list[Merge]
    partitions: int
