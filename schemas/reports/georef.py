"""The ``georef.json`` report: ENU origin, projected CRS, GNSS fix use, trajectory alignment and priors."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.reports.base import Report, Section
from schemas.reports.common import GeodeticOrigin, OptFloat


class FixCounts(Section):
    """What became of the GNSS fixes."""

    total: int = Field(ge=0, description="fixes in the recording")
    used: int = Field(ge=0, description="fixes that passed the status / NaN / sigma checks")
    rejected: dict[Literal["nan", "status", "sigma"], int] = Field(
        description="dropped fixes per reason (reasons with none left out)")


class ResidualBound(Section):
    """The alignment's horizontal residual RMS checked against what the GNSS noise and the fused poses' error
    explain: ``bound_m = georef.residual_bound_factor * sqrt(gnss_sigma_m^2 + pose_sigma_m^2)``."""

    gnss_sigma_m: float = Field(gt=0, description="horizontal GNSS noise, 1-sigma radial [m]")
    gnss_sigma_source: Literal["config", "reported", "unreported"] = Field(
        description="georef.gnss_sigma_m, the RMS of the used fixes' reported horizontal sigma, or "
                    "georef.unreported_gnss_sigma_m when the fixes report no covariance")
    pose_sigma_m: float = Field(ge=0, description="georef.pose_sigma_m: horizontal error of the fused poses [m]")
    factor: float = Field(gt=0, description="georef.residual_bound_factor [-]")
    bound_m: float = Field(gt=0, description="largest acceptable residual_horizontal_rms_m [m]")
    exceeded: bool = Field(description="residual_horizontal_rms_m > bound_m (the stage failed unless "
                           "georef.on_large_residual is warn)")


class Alignment(Section):
    """The similarity mapping the fused trajectory (GNSS antenna track) onto the ENU fixes, and its residuals.

    Residuals are antenna-to-fix distances [m] over the inlier pairs unless named ``_all``.
    """

    pairs: int = Field(ge=0, description="pose/fix pairs (fixes with a fused pose within max_pair_gap_s)")
    inliers: int = Field(ge=0, description="pairs kept by the MAD outlier test")
    rotation_matrix: list[list[float]] = Field(description="3x3 rotation, source world -> ENU, row-major")
    translation_m: list[float] = Field(description="ENU translation [m] (3)")
    scale: float = Field(description="scale (1 unless align is sim3)")
    yaw_deg: float = Field(description="heading of the rotation about up [deg], counter-clockwise from east")
    residual_rms_m: OptFloat
    residual_horizontal_rms_m: OptFloat = Field(description="RMS of the east/north part [m]")
    residual_median_m: OptFloat
    residual_p90_m: OptFloat
    residual_max_m: OptFloat
    residual_rms_all_m: OptFloat = Field(description="RMS over every pair, outliers included [m]")
    trajectory_extent_m: float = Field(description="diagonal of the used fixes' ENU bounding box [m]")
    path_length_m: float = Field(description="length of the polyline through the used fixes [m]")
    bound: ResidualBound = Field(description="the residual check against the GNSS noise")


class PriorCounts(Section):
    """The per-pose ENU translation priors."""

    source: Literal["gnss", "aligned"] = Field(description="georef.prior: interpolated fixes or aligned poses")
    poses: int = Field(ge=0, description="fused poses")
    with_prior: int = Field(ge=0, description="poses that got a prior")


class GeorefReport(Report):
    """``georef.json``: everything downstream needs to place ENU in the world, and how well it fits."""

    origin: GeodeticOrigin = Field(description="WGS84 origin of the local ENU frame")
    crs_epsg: int = Field(description="EPSG code of the projected CRS for GIS outputs (UTM zone by default)")
    fixes: FixCounts
    align: Literal["se3", "sim3", "none"] = Field(description="georef.align: alignment model")
    rotation: Literal["yaw", "full"] = Field(description="georef.rotation: rotation freedom of the alignment")
    alignment: Alignment | None = Field(None, description="absent when align is none or there are no poses")
    priors: PriorCounts
    frames_with_pose: int = Field(ge=0, description="rows of frame_poses")
