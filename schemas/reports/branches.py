"""The ``branches_report.json`` report: tokens, capsules, hazards and the closest approaches along the drive."""

from __future__ import annotations

from pydantic import Field

from schemas.reports.base import Report, Section


class TokenSection(Section):
    """The geometry tokens of the cropped map."""

    map_points: int = Field(description="non-ground map points read from the semantic map")
    used_points: int = Field(description="points kept by the label filter and the workspace crop")
    tokens: int = Field(description="adaptive cells (tokens)")
    branch_like: int = Field(description="tokens with a line-like neighbourhood")
    median_linearity: float = Field(description="median linearity of all tokens [-]")
    wood_labels_used: bool = Field(description="leaf and fruit points were dropped by the semantic labels")
    driven_through: int = Field(description="capsules dropped as driven over: reaching into the swept volume and "
                                "lower than clutter_height_m (ground clutter)")


class Approach(Section):
    """One capsule among the closest to the swept volume."""

    capsule_id: int
    clearance_m: float = Field(description="signed clearance d [m]")
    radius_m: float
    stamp_ns: int = Field(description="stamp of the pose of the closest approach [ns]")
    x_m: float = Field(description="capsule midpoint east [m, ENU]")
    y_m: float = Field(description="capsule midpoint north [m, ENU]")
    z_m: float = Field(description="capsule midpoint up [m, ENU]")


class BranchesReport(Report):
    """``branches_report.json``."""

    skipped: str | None = Field(default=None, description="why no capsules were made (a run without LiDAR); "
                                "null when they were")
    tokens: TokenSection | None
    capsules: int
    hazards: int = Field(description="capsules with clearance below the hazard threshold")
    margin_m: float = Field(description="safety margin m of Eq. 6 [m]")
    hazard_clearance_m: float = Field(description="hazard threshold on d [m]")
    boxes: list[str] = Field(description="names of the swept-volume boxes")
    capsules_by_diameter_mm: dict[str, int] = Field(description="capsule counts by diameter bin [mm]")
    closest_approaches: list[Approach] = Field(description="the capsules of least clearance, closest first")
