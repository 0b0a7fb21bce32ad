"""The ``ingest_report.json`` report: what was read from the recording, per topic, and frame/pose pairing."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section


class Gap(Section):
    """A gap between consecutive kept messages longer than ingest.max_gap_report_s."""

    after_stamp_ns: int = Field(description="stamp of the message before the gap [ns]")
    gap_s: float = Field(description="length of the gap [s]")


class Flagged(Section):
    """A message that was kept (it is in the output table) but is unusable or suspect."""

    index: int = Field(description="its row in the output table (frames.frame_id for images)")
    stamp_ns: int = Field(description="its stamp [ns]")
    reason: str = Field(description="the key it is counted under in ``flagged``")
    detail: str = Field(description="what is wrong, e.g. the JPEG damage or the two image sizes [px]")


class TopicSummary(Section):
    """Messages of one role's topic: read, kept, dropped and flagged per reason, and timing (timing only when
    any kept). ``messages = kept + sum(dropped)``; ``flagged`` counts kept messages."""

    topic: str
    msgtype: str | None = Field(description="ROS message type (null for a folder source without one)")
    messages: int = Field(description="messages read")
    kept: int = Field(description="messages kept (distinct valid stamps): the rows of the output table")
    dropped: dict[str, int] = Field(description="messages not written to the output table, per reason")
    flagged: dict[str, int] = Field(default_factory=dict, description="kept messages that are unusable or "
                                    "suspect, per reason (unreadable_image_header, unsupported_encoding, "
                                    "damaged_jpeg, size_differs_from_camera_info)")
    first_flagged: list[Flagged] = Field(default_factory=list, description="the first 10 flagged messages")
    reordered: int = Field(0, ge=0, description="messages read right after one with a later stamp (sorted into stamp "
                           "order for the small tables; dropped and counted in ``dropped`` for frames and scans)")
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
    usable: int = Field(ge=0, description="frames with nothing flagged (see topics.image.flagged)")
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
