"""Configuration of the report stage."""

from __future__ import annotations

from pydantic import Field

from stages.config import StageConfig


class ReportConfig(StageConfig):
    """The run's HTML report: one self-contained page with embedded figures."""

    title: str = "Orchard yield map"
    """page title (the run name is appended)"""
    dpi: int = Field(110, ge=50, le=300)
    """resolution of the embedded PNG figures [dots per inch]"""
    max_points: int = Field(20000, ge=100)
    """landmarks drawn in the trajectory figure at most (a seeded random subset beyond) [-]"""
    histogram_max_px: float = Field(60.0, gt=0)
    """upper end of the reprojection histograms [px]; larger residuals fall in the last bin"""
    worst_rows: int = Field(50, ge=1)
    """rows of the per-row table shown before it is folded [-]"""
