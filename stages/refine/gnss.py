"""ENU translation priors that know when GNSS is wrong: per-fix sigmas and a robust loss.

Each prior's sigma comes from what the receiver said of its fixes (georef writes the worse of the two
bracketing fixes' reported standard deviation and status): ``sigma = sqrt(max(reported, least(status))^2 +
floor^2)``, horizontal and vertical separately, or the paper's one ``enu_translation_sigma_m`` for every
prior (``weighting: fixed``) and for priors whose fixes reported nothing.

The covariance is ENU; GTSAM's ``PriorFactorPose3`` measures the translation error in the pose's own frame
(the tangent space of ``Pose3`` is (rotation, body translation)), so the ENU covariance is rotated into the
prior's camera frame, ``R^T diag(sigma_h^2, sigma_h^2, sigma_u^2) R``.

A receiver under multipath can keep reporting centimetres while its fixes sit metres off for seconds. The
prior factors therefore carry a robust loss (Cauchy by default): a residual of ``r`` sigmas is weighted
``1 / (1 + (r / k)^2)``, so a block of priors far off pulls the trajectory with a vanishing force, while
honest priors a few sigmas off keep most of their weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from stages.refine.config import GnssPriorsConfig, RefineConfig
from stages.refine.diagnostics import distribution
from stages.refine.problem import UNKNOWN_STATUS, Problem


@dataclass(frozen=True)
class PriorSigmas:
    """Sigmas ``(K, 2)`` (horizontal, vertical) [m] of the priors of frame rows ``rows (K,)``, and whether each
    came from a reported covariance."""

    rows: np.ndarray
    sigma: np.ndarray
    reported: np.ndarray


def prior_sigmas(p: Problem, config: RefineConfig) -> PriorSigmas:
    """The sigma of every prior (see the module docstring)."""
    g = config.gnss
    rows = np.flatnonzero(np.isfinite(p.prior).all(1))
    fixed = np.full((len(rows), 2), config.enu_translation_sigma_m)
    if g.weighting == "fixed" or p.prior_sigma is None:
        return PriorSigmas(rows, fixed, np.zeros(len(rows), bool))
    rep = p.prior_sigma[rows]
    status = p.prior_status[rows] if p.prior_status is not None else np.full(len(rows), UNKNOWN_STATUS)
    least = np.array([g.status_min_sigma_m.get(int(s), 0.0) for s in status.tolist()], float)
    reported = np.isfinite(rep).all(1)
    sigma = np.sqrt(np.maximum(rep, least[:, None]) ** 2 + g.floor_m ** 2)
    return PriorSigmas(rows, np.where(reported[:, None], sigma, fixed), reported)


def loss(g: GnssPriorsConfig) -> gtsam.noiseModel.mEstimator.Base | None:
    if g.loss == "huber":
        return gtsam.noiseModel.mEstimator.Huber.Create(g.loss_k)
    if g.loss == "cauchy":
        return gtsam.noiseModel.mEstimator.Cauchy.Create(g.loss_k)
    return None


def robust_weight(r: np.ndarray, g: GnssPriorsConfig) -> np.ndarray:
    """The loss's weight ``(K,)`` at whitened residuals ``r (K,)`` [sigma] (1 for the Gaussian)."""
    k = g.loss_k
    if g.loss == "huber":
        return np.minimum(1.0, k / np.maximum(r, 1e-12))
    if g.loss == "cauchy":
        return 1.0 / (1.0 + (r / k) ** 2)
    return np.ones_like(r)


def whitened_residuals(p: Problem, t: np.ndarray, ps: PriorSigmas) -> np.ndarray:
    """Mahalanobis distance ``(K,)`` [sigma] of the pose centres ``t (F, 3)`` [m] from their priors."""
    d = t[ps.rows] - p.prior[ps.rows]
    return np.sqrt((d[:, :2] ** 2).sum(1) / ps.sigma[:, 0] ** 2 + d[:, 2] ** 2 / ps.sigma[:, 1] ** 2)


def prior_report(p: Problem, t: np.ndarray, config: RefineConfig) -> dict:
    """The report's ``gnss_priors`` section at the solution's pose centres ``t (F, 3)`` [m]."""
    ps = prior_sigmas(p, config)
    r = whitened_residuals(p, t, ps)
    low = ps.rows[robust_weight(r, config.gnss) < 0.5]
    status = p.prior_status[ps.rows] if p.prior_status is not None else np.full(len(ps.rows), UNKNOWN_STATUS)
    values, counts = np.unique(status, return_counts=True)
    return {"weighting": config.gnss.weighting, "loss": config.gnss.loss, "priors": len(ps.rows),
            "with_reported_sigma": int(ps.reported.sum()),
            "by_status": {("none" if v == UNKNOWN_STATUS else str(int(v))): int(c) for v, c in zip(values, counts)},
            "sigma_h_m": distribution(ps.sigma[:, 0]), "sigma_u_m": distribution(ps.sigma[:, 1]),
            "whitened_residual": distribution(r), "downweighted": len(low),
            "downweighted_frame_ids": p.frame_id[low][:20].tolist()}


__all__ = ["PriorSigmas", "loss", "prior_report", "prior_sigmas", "robust_weight",
           "whitened_residuals"]
