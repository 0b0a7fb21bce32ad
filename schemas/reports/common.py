"""Sections shared by several reports: the geodetic origin, lists of problem frames, distributions."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Section

OptFloat = float | None
"""a statistic that is null when undefined (no values; NaN is written as null)"""


class GeodeticOrigin(Section):
    """The WGS84 point at the origin of the run's local ENU frame."""

    latitude_deg: float = Field(description="geodetic latitude [deg], WGS84")
    longitude_deg: float = Field(description="longitude [deg], WGS84, east positive")
    altitude_m: float = Field(description="ellipsoidal height [m], WGS84")

    def as_tuple(self) -> tuple[float, float, float]:
        """``(latitude_deg, longitude_deg, altitude_m)``."""
        return self.latitude_deg, self.longitude_deg, self.altitude_m


class FrameList(Section):
    """Frames with a problem: how many, and the first few ids (the count is always complete)."""

    count: int = Field(ge=0, description="number of frames")
    first_frame_ids: list[int] = Field(description="the first frame ids (frames.frame_id), ascending")


class Distribution(Section):
    """Summary of a sample: size, moments and quantiles of its finite values, and shares above thresholds.

    The unit is the unit of the field holding it (``*_m``, ``*_px``, ``*_deg``); the moments are absent
    when no value is finite. ``share_above_T_%`` [%] counts non-finite values as above every threshold.
    """

    count: int = Field(ge=0, description="number of values, finite or not")
    mean: OptFloat = None
    median: OptFloat = None
    p90: OptFloat = Field(None, description="90th percentile")
    p95: OptFloat = Field(None, description="95th percentile")
    max: OptFloat = None
    share_above_1_pct: float | None = Field(None, alias="share_above_1_%", description="share above 1 [%]")
    share_above_5_pct: float | None = Field(None, alias="share_above_5_%", description="share above 5 [%]")
    share_above_10_pct: float | None = Field(None, alias="share_above_10_%", description="share above 10 [%]")


class Spread(Section):
    """Mean, median and central 90% range of the finite values of a sample (all null when none is finite)."""

    mean: OptFloat
    median: OptFloat
    p05: OptFloat = Field(description="5th percentile")
    p95: OptFloat = Field(description="95th percentile")
