"""Diagnostics of a refinement (paper 4.2-4.3): reprojection, pose corrections, between residuals, worst frames.

Everything is computed with numpy from the problem and two :class:`State` s (before: fused poses and DLT
points; after: the solver's), independently of the solver's own error bookkeeping.
"""

from __future__ import annotations

import numpy as np

from stages.common.projection import reprojection_px, to_camera
from stages.common.segments import segment_median
from stages.refine.problem import Problem
from stages.refine.state import State


def observation_errors_px(p: Problem, s: State) -> np.ndarray:
    """Pixel reprojection error ``(M,)`` of every observation of ``p`` at the state ``s``; ``inf`` behind or
    at the camera (:func:`stages.common.projection.reprojection_px`)."""
    Xc = to_camera(s.X[p.obs_landmark], s.R[p.obs_frame], s.t[p.obs_frame])
    return reprojection_px(p.intrinsics, Xc, p.uv)


def distribution(v: np.ndarray, thresholds: tuple[float, ...] = ()) -> dict[str, float]:
    """mean, median, p90, p95, max of ``v`` and the share [%] above each threshold (non-finite values count
    as above every threshold and are left out of the moments)."""
    f = v[np.isfinite(v)]
    out: dict[str, float] = {"count": int(len(v))}
    if len(f):
        out.update(mean=float(f.mean()), median=float(np.median(f)), p90=float(np.percentile(f, 90)),
                   p95=float(np.percentile(f, 95)), max=float(f.max()))
    for t in thresholds:
        out[f"share_above_{t:g}_%"] = float(100.0 * np.mean(~(v <= t))) if len(v) else 0.0
    return out


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle [deg] of ``Ra^T Rb`` for stacks ``(N, 3, 3)``."""
    tr = np.einsum("nji,nji->n", Ra, Rb)
    return np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))


def pose_corrections(before: State, after: State) -> tuple[np.ndarray, np.ndarray]:
    """Translation change ``dt`` [m] and rotation change ``dR`` [deg] of every pose."""
    return np.linalg.norm(after.t - before.t, axis=1), rotation_angle_deg(before.R, after.R)


def between_residuals(p: Problem, s: State, sigma_t: float, sigma_r_deg: float) -> dict[str, dict]:
    """Residuals of the between factors at ``s`` against the fused relative motions: translation [m],
    rotation [deg], and both divided by their (gap-widened) sigmas."""
    if p.n_frames < 2:
        return {}
    gap = np.sqrt(np.maximum(np.diff(p.frame_id), 1))
    Rm = np.einsum("nji,njk->nik", p.R[:-1], p.R[1:])
    tm = np.einsum("nji,nj->ni", p.R[:-1], p.t[1:] - p.t[:-1])
    Re = np.einsum("nji,njk->nik", s.R[:-1], s.R[1:])
    te = np.einsum("nji,nj->ni", s.R[:-1], s.t[1:] - s.t[:-1])
    dt = np.linalg.norm(te - tm, axis=1)
    dr = rotation_angle_deg(Rm, Re)
    return {"translation_m": distribution(dt), "rotation_deg": distribution(dr),
            "translation_normalised": distribution(dt / (sigma_t * gap), (1.0, 5.0)),
            "rotation_normalised": distribution(dr / (sigma_r_deg * gap), (1.0, 5.0))}


def per_frame_median(p: Problem, err: np.ndarray) -> np.ndarray:
    """Median reprojection error ``(F,)`` [px] of each frame's observations (NaN for frames without)."""
    return segment_median(err, p.obs_frame, p.n_frames, np.isfinite(err))


def worst_frames(p: Problem, before: np.ndarray, after: np.ndarray, n: int) -> list[dict]:
    """The ``n`` frames with the largest median reprojection error after refinement."""
    fa, fb = per_frame_median(p, after), per_frame_median(p, before)
    cnt = np.bincount(p.obs_frame, minlength=p.n_frames)
    has = np.flatnonzero(cnt > 0)
    top = has[np.argsort(-fa[has], kind="stable")[:n]]
    return [{"frame_id": int(p.frame_id[i]), "median_after_px": float(fa[i]), "median_before_px": float(fb[i]),
             "observations": int(cnt[i])} for i in top]


def summarise(p: Problem, before: State, after: State, sigma_t: float, sigma_r_deg: float, n_worst: int) -> dict:
    """The report's ``diagnostics`` section."""
    eb, ea = observation_errors_px(p, before), observation_errors_px(p, after)
    dt, dr = pose_corrections(before, after)
    has_prior = np.isfinite(p.prior).all(1)
    big = np.argsort(-dt, kind="stable")[:n_worst]
    return {
        "reprojection_px": {"before": distribution(eb, (5.0, 10.0)), "after": distribution(ea, (5.0, 10.0))},
        "pose_correction": {"dt_m": distribution(dt), "dR_deg": distribution(dr),
                            "largest": [{"frame_id": int(p.frame_id[i]), "dt_m": float(dt[i]), "dR_deg": float(dr[i])}
                                        for i in big]},
        "between_residuals": {"before": between_residuals(p, before, sigma_t, sigma_r_deg),
                              "after": between_residuals(p, after, sigma_t, sigma_r_deg)},
        "enu_prior_residual_m": {
            "before": distribution(np.linalg.norm(before.t[has_prior] - p.prior[has_prior], axis=1)),
            "after": distribution(np.linalg.norm(after.t[has_prior] - p.prior[has_prior], axis=1))},
        "worst_frames": worst_frames(p, eb, ea, n_worst),
    }
