"""The yield stage's sizing step: radius, volume and their uncertainty for every landmark."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from schemas.errors import StageError
from schemas.types import Intrinsics
from stages.yieldmap import box_response
from stages.yieldmap.config import YieldConfig
from stages.yieldmap.plausibility import outliers
from stages.yieldmap.size import apple_radius, box_sigma, sphere_volume
from stages.yieldmap.uncertainty import VolumeDraws, covariance_factors, depth_sigma, draw_volumes
from stages.yieldmap.views import SizeViews, observation_scores, size_views

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ApplesSizing:
    """Per-apple results of the sizing step: ``(N,)`` arrays and the box-noise figures."""

    measured: np.ndarray
    """bool: radius measured from the views"""
    implausible: np.ndarray
    """bool: measured radius outside the plausible range (imputed instead)"""
    outlier: np.ndarray
    """bool: measured radius inside the range but an outlier of the size distribution (imputed instead)"""
    size_z: np.ndarray
    """robust z of the measured log-volume (NaN: not measured inside the plausible range)"""
    radius_m: np.ndarray
    """nominal radius [m] (measured or imputed)"""
    radius_sd_m: np.ndarray
    """Monte Carlo radius sd [m]"""
    n_views: np.ndarray
    """size views per apple"""
    depth_sd_m: np.ndarray
    """depth sd along the size views [m]"""
    volume_m3: np.ndarray
    """nominal volume [m^3]"""
    box_sigma_px: float
    box_sigma_source: str
    """'config' or 'estimated'"""
    score_slope: float | None
    """the detector's box-size response to its score used [1/score] (0: none; None: no scores)"""
    n_bad_cov: int
    """landmarks whose covariance is not finite"""


    views: SizeViews
    """the size views of every landmark"""
    volume_draws_m3: np.ndarray
    """``(N, samples)`` Monte Carlo volumes [m^3]"""

    @property
    def source(self) -> np.ndarray:
        """``(N,)`` radius source: 'measured', 'implausible' or 'outlier' (both imputed), or 'imputed'."""
        return np.where(self.measured, "measured", np.where(self.implausible, "implausible",
                                                            np.where(self.outlier, "outlier", "imputed")))


def size_apples(config: YieldConfig, ids: np.ndarray, xyz: np.ndarray, cov: np.ndarray, observations,
                poses_refined, intr: Intrinsics, tracks=None) -> ApplesSizing:
    """Radius [m] of every landmark ``ids`` at ENU ``xyz`` ``(N, 3)`` with marginal covariances ``cov``
    ``(N, 9)`` [m^2], from its largest-box views in ``observations`` through ``poses_refined`` (with ``tracks``:
    detected boxes only, corrected for the detector's score response); implausible or unmeasured radii take the
    median measured radius; Monte Carlo radius and volume draws."""
    sc, uc = config.size, config.uncertainty
    n = len(ids)
    scores = observation_scores(observations, tracks) if tracks is not None else None
    if scores is not None and not sc.detected_only:
        scores = np.where(np.isfinite(scores), scores, 1.0)  # propagated boxes stay, uncorrected
    views = size_views(ids, xyz, observations, poses_refined, top=sc.top_views, inliers_only=sc.views == "inliers",
                       min_depth_m=sc.min_depth_m, rank_by=sc.rank_by,
                       image_size=None if sc.border_px is None else (intr.width, intr.height),
                       border_px=sc.border_px or 0.0, score=scores, touch_gap_px=sc.touch_gap_px)
    slope = sc.score_slope if sc.score_slope is not None else box_response.score_slope(views, intr.fx, intr.fy,
                                                                                      sc.model)
    if slope or sc.box_scale != 1.0:
        log.info("yield: boxes scaled to the fruit's silhouette: score response %.3f / score, box scale %.3f",
                 slope, sc.box_scale)
        views = box_response.corrected(views, slope, sc.box_scale)
    raw_radius = apple_radius(views, intr.fx, intr.fy, sc.model)
    lo_mm, hi_mm = sc.plausible_radius_mm
    implausible = np.isfinite(raw_radius) & ((raw_radius < lo_mm / 1000.0) | (raw_radius > hi_mm / 1000.0))
    if implausible.any():
        log.info("yield: %d landmark(s) measure outside %.0f-%.0f mm radius; their radius is imputed",
                 int(implausible.sum()), lo_mm, hi_mm)
    radius = np.where(implausible, np.nan, raw_radius)
    size_z, outlier = outliers(radius, config.plausibility.max_robust_z)
    if outlier.any():
        log.info("yield: %d landmark(s) are size outliers (|robust z of log-volume| > %s); their radius is imputed",
                 int(outlier.sum()), config.plausibility.max_robust_z)
    radius = np.where(outlier, np.nan, radius)
    measured = np.isfinite(radius)
    if n and not measured.any():
        raise StageError(f"yield: none of the {n} landmarks has a usable size view (an observation with a box, a "
                         f"refined pose and depth >= {sc.min_depth_m} m)")
    radius_nom = np.where(measured, radius, np.median(radius[measured]) if measured.any() else np.nan)
    sigma_src = "config" if uc.box_sigma_px is not None else "estimated"
    sigma = float(uc.box_sigma_px) if uc.box_sigma_px is not None else box_sigma(views, radius, intr.fx, intr.fy,
                                                                                  model=sc.model)
    factors, n_bad_cov = covariance_factors(cov)
    if n_bad_cov:
        log.warning("yield: %d landmark covariance(s) are not finite; their position uncertainty is ignored",
                    n_bad_cov)
    d_sd = depth_sigma(views, factors)
    draws: VolumeDraws | None = draw_volumes(views, factors, radius, intr.fx, intr.fy, sigma, uc.samples, uc.seed,
                                             sc.model) if n else None
    return ApplesSizing(
        measured=measured, implausible=implausible, outlier=outlier, size_z=size_z, radius_m=radius_nom,
        radius_sd_m=np.std(draws.radius_m, axis=1) if draws is not None else np.zeros(0), n_views=views.n_views,
        depth_sd_m=d_sd, volume_m3=sphere_volume(radius_nom) if n else np.zeros(0), box_sigma_px=sigma,
        box_sigma_source=sigma_src, score_slope=None if scores is None else float(slope), n_bad_cov=n_bad_cov, views=views,
        volume_draws_m3=draws.volume_m3 if draws is not None else np.zeros((0, uc.samples)))
