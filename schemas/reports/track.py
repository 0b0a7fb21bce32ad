"""The ``track_report.json`` report: tracker inputs, windows and stitching, tracks kept, rows, timings."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section
from schemas.reports.common import FrameList


class Windows(Section):
    """The overlapping time windows and their stitching."""

    count: int
    frames: int | None = Field(None, description="track.windows.frames")
    overlap_frames: int | None = Field(None, description="track.windows.overlap_frames")
    frames_tracked: int = Field(description="frames summed over windows (overlaps counted twice)")
    boundaries: int
    joined: int = Field(description="tracks continued across a window boundary")
    started_at_boundary: int


class Tracks(Section):
    candidates: int = Field(description="stitched tracks before the length filter")
    dropped_short: int = Field(description="tracks visible in fewer than min_track_length frames")
    kept: int
    mean_visible_frames: float


class Rows(Section):
    """Rows of the tracks table."""

    total: int
    visible: int
    detected: int
    propagated: int


class Flow(Section):
    """Point-tracker counters (absent for box trackers)."""

    flow_points: int | None = None
    flow_rejected_by_prior: int | None = None
    duplicates_folded: int | None = None


class Timing(Section):
    """Wall time summed over windows [s]."""

    read: float
    decode: float
    track: float


class TrackReport(Report):
    """``track_report.json``."""

    tracker: str = Field(description="track.tracker")
    motion_prior: str | None = Field(description="points tracker's motion prior mode (null for others)")
    frames: int
    frames_without_detections: FrameList
    frames_without_pose: FrameList
    detections: int
    detections_query_score: int = Field(description="detections scoring at least points.min_query_score")
    frames_decoded: int
    undecodable_frames: FrameList
    images_used: bool
    windows: Windows
    tracks: Tracks
    rows: Rows
    flow: Flow
    timing_s: Timing
