"""Configuration of the georef stage."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from stages.config import (
    FiniteFloat,
    LatitudeDeg,
    LongitudeDeg,
    ProjectedEpsg,
    StageConfig,
)


class GeorefConfig(StageConfig):
    """GNSS -> local ENU, alignment of the fused trajectory to it, per-pose ENU priors, projected CRS."""

    origin_latitude_deg: LatitudeDeg | None = None
    """ENU origin latitude [deg]; unset: the first valid fix"""
    origin_longitude_deg: LongitudeDeg | None = None
    """ENU origin longitude [deg]; unset: the first valid fix"""
    origin_altitude_m: float | None = Field(None, ge=-11_000.0, le=100_000.0)
    """ENU origin ellipsoidal height [m], -11 km to 100 km; unset: the first valid fix"""
    min_status: int = Field(0, ge=-1, le=2)
    """fixes with NavSatStatus.status below this are dropped (-1 no fix, 0 fix, 1 SBAS, 2 GBAS/RTK)"""
    max_horizontal_sigma_m: float | None = Field(None, gt=0)
    """drop fixes whose reported horizontal standard deviation exceeds this [m]; unset: keep all"""
    align: Literal["se3", "sim3", "none"] = "se3"
    """alignment of the fused trajectory to GNSS ENU: rigid, rigid + scale (odometry frames), or none"""
    rotation: Literal["yaw", "full"] = "yaw"
    """rotation estimated by the alignment: heading only (gravity-aligned platforms) or full 3D"""
    min_displacement_m: float = Field(1.0, gt=0)
    """pairs of samples used for the displacement-based rotation are at least this far apart [m]"""
    max_pair_gap_s: float = Field(0.5, gt=0)
    """a GNSS fix is paired with a pose only if poses exist within this time on both sides [s]"""
    outlier_mad_k: float = Field(4.0, gt=0)
    """pairs with residual above median + k * 1.4826 * MAD are excluded and the alignment refit"""
    prior: Literal["gnss", "aligned"] = "gnss"
    """ENU translation prior per pose: GNSS interpolated at the pose stamp, or the aligned pose itself"""
    max_prior_gap_s: float = Field(1.0, gt=0)
    """no GNSS prior for a pose whose bracketing fixes are further apart than this [s]"""
    lever_arm_m: tuple[FiniteFloat, FiniteFloat, FiniteFloat] = (0.0, 0.0, 0.0)
    """GNSS antenna position in the camera frame (x right, y down, z forward) [m]"""
    frame_pose: Literal["interpolate", "nearest"] = "interpolate"
    """pose of a frame: interpolated between the bracketing poses (slerp), or the nearest pose"""
    crs_epsg: ProjectedEpsg | None = None
    """projected CRS for export (EPSG code); unset: the UTM zone of the origin"""
    residual_bound_factor: float = Field(4.0, gt=0)
    """the stage fails (or warns, see on_large_residual) when the alignment's horizontal residual RMS exceeds
    this multiple of sqrt(gnss_sigma^2 + pose_sigma_m^2) [-]. The residual of a good alignment is the GNSS
    noise and the fused poses' error added in quadrature, and the RMS over the >= 50 pairs of a run is within
    ~20 % of its sigma (chi distribution), so 4 only trips on a fault: stamps that do not match, a wrong
    lever arm or frame, a trajectory from another run"""
    gnss_sigma_m: float | None = Field(None, gt=0)
    """horizontal GNSS noise, 1-sigma radial [m]; unset: the RMS of the used fixes' reported horizontal sigma
    sqrt(cov_EE + cov_NN), or unreported_gnss_sigma_m when they report no covariance"""
    unreported_gnss_sigma_m: float = Field(0.5, gt=0)
    """horizontal GNSS noise assumed when the fixes report no covariance (a folder source's CSV) [m]: an RTK
    receiver's float solution or SBAS; set gnss_sigma_m for a plainer receiver"""
    pose_sigma_m: float = Field(0.15, ge=0)
    """horizontal error of the fused GNSS-VIO poses against the true track, 1-sigma radial [m] (slow VIO
    drift of ~0.1 m per axis)"""
    on_large_residual: Literal["fail", "warn"] = "fail"
    """what a residual above the bound does: fail the stage, or log a warning and go on"""
