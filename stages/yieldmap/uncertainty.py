"""Uncertainty of radius, volume and mass: Monte Carlo over landmarks, then the density range.

Method. For every apple ``k`` and draw ``s`` (``S`` draws, seeded):

1. the landmark is displaced by ``dX ~ N(0, Sigma_k)`` (its marginal covariance
   after refinement), which moves the landmark in *all* its size views together:
   ``p_i' = p_i + R_i^T dX`` (``R_i`` the camera-to-ENU rotation of view ``i``), so depth
   errors are correlated across views, as they are in reality;
2. every box width and height gets independent noise ``N(0, sigma_box^2)``
   (``sigma_box`` configured, or estimated from the data by
   :func:`stages.yieldmap.size.box_sigma`);
3. the radius is recomputed as the median over the views, and ``V_ks = 4/3 pi r^3``.

Apples without a usable view take the median radius, and their draws are the
nominal volumes of randomly chosen measured apples (the population spread).

Any group (cell, row, tree, the block) has volume draws ``V_gs = sum_k V_ks``,
summed per draw so that no independence between apples is assumed beyond what
the draws carry. Its measurement interval ``[V_lo, V_hi]`` is the central
``level`` quantile range of ``V_gs``, widened if needed to contain the nominal
volume. The bulk density is not a random quantity here but a sensitivity range
(the paper's Table 3), so the reported mass interval is the conservative
combination ``[rho_min V_lo, rho_max V_hi]``; the nominal mass is ``rho_ref V``.
The summary also lists the two parts separately (measurement only at
``rho_ref``; density only at the nominal volume).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from schemas.errors import StageError
from stages.yieldmap.size import masked_median, sphere_volume, view_radius
from stages.yieldmap.views import SizeViews

log = logging.getLogger(__name__)

_CHUNK_ELEMENTS = 4_000_000  # draws x apples x views per vectorised step (bounded memory)


@dataclass(frozen=True)
class VolumeDraws:
    """Monte Carlo result: ``radius_m (N, S)`` and ``volume_m3 (N, S)`` draws per apple."""

    radius_m: np.ndarray
    volume_m3: np.ndarray


def covariance_factors(cov: np.ndarray) -> tuple[np.ndarray, int]:
    """Square-root factors ``L (N, 3, 3)`` with ``L L^T = Sigma`` of row-major covariances ``(N, 9)`` [m^2].

    Covariances are symmetrised and negative eigenvalues clipped to zero; a
    non-finite covariance gives a zero factor (no position uncertainty). Also
    returns how many were non-finite.
    """
    c = np.asarray(cov, float).reshape(-1, 3, 3)
    bad = ~np.isfinite(c).all(axis=(1, 2))
    c = np.where(bad[:, None, None], 0.0, c)
    c = 0.5 * (c + np.swapaxes(c, 1, 2))
    lam, vec = np.linalg.eigh(c)
    return vec * np.sqrt(np.clip(lam, 0.0, None))[:, None, :], int(bad.sum())


def depth_sigma(views: SizeViews, factors: np.ndarray) -> np.ndarray:
    """Median over size views of the depth standard deviation ``sqrt(a^T Sigma a)`` [m]; NaN without views."""
    proj = np.einsum("ntj,njk->ntk", views.axis, factors)  # a^T L
    sd = np.sqrt(np.sum(proj * proj, axis=-1))
    return masked_median(sd, views.valid)


def draw_volumes(views: SizeViews, factors: np.ndarray, radius_m: np.ndarray, fx: float, fy: float,
                 box_sigma_px: float, samples: int, seed: int, model: str = "perspective") -> VolumeDraws:
    """Monte Carlo draws of radius [m] and volume [m^3] per apple, shape ``(N, samples)``."""
    rng = np.random.default_rng(seed)
    n, top = views.valid.shape
    r_draws = np.empty((n, samples))
    if n:
        chunk = max(1, _CHUNK_ELEMENTS // max(1, n * top))
        for s0 in range(0, samples, chunk):
            m = min(chunk, samples - s0)
            eps = rng.standard_normal((m, n, 3))
            dx = np.einsum("njk,mnk->mnj", factors, eps)
            cam = views.cam_m[None] + np.einsum("ntij,mnj->mnti", views.rot, dx)
            w = views.w_px[None] + box_sigma_px * rng.standard_normal((m, n, top))
            h = views.h_px[None] + box_sigma_px * rng.standard_normal((m, n, top))
            ok = views.valid[None] & (cam[..., 2] > 0)
            cam = np.where(ok[..., None], cam, 1.0)
            r = masked_median(view_radius(np.maximum(w, 0.0), np.maximum(h, 0.0), cam, fx, fy, model), ok)
            r_draws[:, s0:s0 + m] = r.T
    measured = np.isfinite(radius_m)
    missing = ~np.isfinite(r_draws) & measured[:, None]
    if missing.any():  # a draw pushed every view behind the camera: keep the nominal radius for it
        r_draws = np.where(missing, radius_m[:, None], r_draws)
    if (~measured).any():
        pool = radius_m[measured]
        if len(pool) == 0:
            raise StageError("yield: no apple has a usable size view (box and positive depth) to impute "
                             "the others from")
        pick = rng.integers(0, len(pool), size=(int((~measured).sum()), samples))
        r_draws[~measured] = pool[pick]
    return VolumeDraws(r_draws, sphere_volume(r_draws))


@dataclass(frozen=True)
class Interval:
    """Nominal mass and its interval per group [kg], plus the two parts of the interval."""

    mass_kg: np.ndarray
    lo_kg: np.ndarray
    hi_kg: np.ndarray
    measurement_lo_kg: np.ndarray
    measurement_hi_kg: np.ndarray


def group_intervals(groups: np.ndarray, n_groups: int, volume_m3: np.ndarray, draws_m3: np.ndarray,
                    rho_ref: float, rho_min: float, rho_max: float, level: float) -> Interval:
    """Mass and interval [kg] of every group ``0..n_groups-1``; apples with ``groups < 0`` belong to none.

    ``volume_m3 (N,)`` nominal volumes, ``draws_m3 (N, S)`` their Monte Carlo
    draws. Group draws are per-draw sums (a sparse indicator product).
    """
    groups = np.asarray(groups, np.int64)
    inside = groups >= 0
    idx = np.flatnonzero(inside)
    G = sp.csr_matrix((np.ones(len(idx)), (groups[idx], idx)), shape=(n_groups, len(groups)))
    v_nom = G @ volume_m3 if len(groups) else np.zeros(n_groups)
    v_draw = G @ draws_m3 if len(groups) else np.zeros((n_groups, draws_m3.shape[1] if draws_m3.ndim == 2 else 1))
    return _interval(np.asarray(v_nom), np.asarray(v_draw), rho_ref, rho_min, rho_max, level)


def _interval(v_nom: np.ndarray, v_draw: np.ndarray, rho_ref: float, rho_min: float, rho_max: float,
              level: float) -> Interval:
    a = (1.0 - level) / 2.0
    if v_draw.shape[-1] == 0:
        q_lo = q_hi = v_nom
    else:
        q_lo, q_hi = np.quantile(v_draw, [a, 1.0 - a], axis=-1)
    return Interval(rho_ref * v_nom, rho_min * q_lo, rho_max * q_hi, rho_ref * q_lo, rho_ref * q_hi)


def total_interval(volume_m3: np.ndarray, draws_m3: np.ndarray, rho_ref: float, rho_min: float, rho_max: float,
                   level: float) -> Interval:
    """The block total as a one-group :class:`Interval`."""
    return group_intervals(np.zeros(len(volume_m3), np.int64), 1, volume_m3, draws_m3, rho_ref, rho_min, rho_max,
                           level)
