"""The ``detect_report.json`` report: frames read, problem frames, detection and score statistics."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.reports.base import Report, Section
from schemas.reports.common import FrameList


class PerFrame(Section):
    """Detections per decoded frame."""

    mean: float
    median: float
    max: int


class Scores(Section):
    """Detection scores (0-1)."""

    min: float
    median: float
    max: float


class DetectReport(Report):
    """``detect_report.json``."""

    backend: str = Field(description="detect.backend")
    tasks: int = Field(description="partitions of frame row groups")
    frames: int
    frames_decoded: int
    undecodable_frames: FrameList
    frames_without_detections: FrameList
    detections: int
    detections_per_frame: PerFrame | None = Field(description="null when no frame was decoded")
    score: Scores | None = Field(description="null without detections")
    apple_diameter_px: float | None = Field(None, description="colour detector: expected apple diameter [px]")
    apple_diameter_source: Literal["config", "camera", "fallback"] | None = None
