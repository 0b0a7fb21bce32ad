"""The alignment's residual checked against the GNSS noise: a residual no noise explains is a fault.

Reversed or shuffled stamps, a trajectory from another run or a wrong frame still give "an" alignment;
only its residual shows that the trajectory and the fixes do not describe one motion.
"""

from __future__ import annotations

import logging

import numpy as np

from schemas.errors import InputDataError
from schemas.reports.georef import ResidualBound
from stages.georef.config import GeorefConfig

log = logging.getLogger(__name__)


def reported_sigma_h(gnss_covariance: np.ndarray, covariance_type: np.ndarray) -> np.ndarray:
    """Each fix's reported horizontal sigma, radial, sqrt(cov_EE + cov_NN) [m]; NaN where the fix reports
    none (covariance type 0 "unknown", or non-finite)."""
    cov = np.asarray(gnss_covariance, float).reshape(-1, 9)
    sig = np.sqrt(np.maximum(cov[:, 0], 0) + np.maximum(cov[:, 4], 0))
    return np.where((np.asarray(covariance_type) > 0) & np.isfinite(sig) & (sig > 0), sig, np.nan)


def residual_bound(config: GeorefConfig, sigma_h: np.ndarray, residual_h_rms_m: float | None) -> ResidualBound:
    """The bound for the inlier fixes' reported ``sigma_h`` (NaN: unreported) and whether the residual exceeds it."""
    reported = sigma_h[np.isfinite(sigma_h)]
    if config.gnss_sigma_m is not None:
        sigma, source = config.gnss_sigma_m, "config"
    elif reported.size:
        sigma, source = float(np.sqrt(np.mean(reported ** 2))), "reported"
    else:
        sigma, source = config.unreported_gnss_sigma_m, "unreported"
    bound = config.residual_bound_factor * float(np.hypot(sigma, config.pose_sigma_m))
    exceeded = residual_h_rms_m is not None and not residual_h_rms_m <= bound  # NaN exceeds
    return ResidualBound(gnss_sigma_m=sigma, gnss_sigma_source=source, pose_sigma_m=config.pose_sigma_m,
                         factor=config.residual_bound_factor, bound_m=bound, exceeded=exceeded)


def check_residual(config: GeorefConfig, bound: ResidualBound, residual_h_rms_m: float | None, pairs: int) -> None:
    """Fail (or warn, georef.on_large_residual) when the residual exceeds the bound, naming both and the unit."""
    if not bound.exceeded:
        return
    sigma_from = {"config": "georef.gnss_sigma_m", "reported": "the fixes' reported covariance",
                  "unreported": "georef.unreported_gnss_sigma_m: the fixes report no covariance"}[bound.gnss_sigma_source]
    msg = (f"alignment residual_horizontal_rms_m {residual_h_rms_m:.3f} m over {pairs} pose/GNSS pairs exceeds "
           f"the bound {bound.bound_m:.3f} m = georef.residual_bound_factor {bound.factor:g} x sqrt(GNSS sigma "
           f"{bound.gnss_sigma_m:.3f} m ({sigma_from})^2 + georef.pose_sigma_m {bound.pose_sigma_m:g} m^2): the "
           "poses and the fixes do not describe one motion (check their stamps, frames and lever arm)")
    if config.on_large_residual == "warn":
        log.warning("georef: %s; going on (georef.on_large_residual: warn)", msg)
        return
    raise InputDataError(f"{msg}; georef.on_large_residual: warn accepts it")
