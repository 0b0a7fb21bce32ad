"""The ``ingest_report.json`` report: what was read from the recording, per topic, and frame/pose pairing."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section


class Gap(Section):
    """A gap between consecutive kept messages longer than ingest.max_gap_report_s."""

    after_stamp_ns: int = Field(description="stamp of the message before the gap [ns]")
    gap_s: float = Field(description="length of the gap [s]")


class TopicSummary(Section):
    """Messages of one role's topic: read, kept, dropped per reason, and timing (timing only when any kept)."""

    topic: str
    msgtype: str | None = Field(description="ROS message type (null for a folder source without one)")
    messages: int = Field(description="messages read")
    kept: int = Field(description="messages kept (distinct valid stamps)")
    dropped: dict[str, int] = Field(description="dropped messages per reason")
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    span_s: float | None = Field(None, description="last - first kept stamp [s]")
    rate_hz: float | None = Field(None, description="mean message rate [Hz] (null for a zero span)")
    max_gap_s: float | None = Field(None, description="largest stamp gap [s]")
    gaps: list[Gap] | None = Field(None, description="the first 50 long gaps")
    n_gaps: int | None = Field(None, description="number of long gaps")


class FramePairing(Section):
    """Frames and their nearest fused pose within ingest.pose_tolerance_ns."""

    total: int = Field(description="camera frames")
    with_pose: int
    without_pose: int
    without_pose_first_ids: list[int] = Field(description="the first 20 frame ids without a pose")
    max_abs_pose_dt_ms: float | None = Field(description="largest |frame - pose| stamp difference [ms]")


class IngestReport(Report):
    """``ingest_report.json``."""

    sources: list[str] = Field(description="the bags or folder read")
    topics: dict[str, TopicSummary] = Field(description="per role (image, gnss, poses, ...)")
    frames: FramePairing
    lidar_scans: int
    camera: bool = Field(description="camera intrinsics were found")
