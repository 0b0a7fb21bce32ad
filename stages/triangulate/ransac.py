"""Robust triangulation of a batch of tracks: RANSAC over view pairs, re-triangulation, statistics, gates.

Every step works on whole arrays of tracks ``(T, ...)``, their selected views ``(T, V)`` and hypotheses
``(T, H)``; nothing loops over tracks or views in Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.types import Intrinsics
from stages.common.projection import reprojection_px, to_camera
from stages.common.segments import segment_max, segment_mean, segment_median
from stages.common.triangulation import dlt, normalise
from stages.triangulate.config import TriangulateConfig
from stages.triangulate.gates import line_error_px, verdict
from stages.triangulate.observations import TrackBatch
from stages.triangulate.parallax import max_parallax_deg
from stages.triangulate.sampling import view_pairs
from stages.triangulate.views import spread_views


@dataclass(frozen=True)
class BatchResult:
    """Per track ``(T,)``: ``xyz`` ``(T, 3)`` [m, ENU; NaN when no point], ``n_obs``, ``n_inliers``,
    ``parallax_deg``, ``median_reproj_px``, ``range_m`` (NaN when undefined) and ``code``
    (:class:`stages.triangulate.gates.Reject`). Per observation ``(N,)``: ``inlier`` and ``reproj_px``."""

    track_id: np.ndarray
    xyz: np.ndarray
    n_obs: np.ndarray
    n_inliers: np.ndarray
    parallax_deg: np.ndarray
    median_reproj_px: np.ndarray
    range_m: np.ndarray
    code: np.ndarray
    inlier: np.ndarray
    reproj_px: np.ndarray


def triangulate_batch(batch: TrackBatch, *, intrinsics: Intrinsics, config: TriangulateConfig) -> BatchResult:
    """DLT/RANSAC triangulation and gating of every track of ``batch`` (module-level: a partition task)."""
    T, seg = len(batch.track_id), batch.segment
    xn = normalise(batch.uv, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy)
    origin = segment_mean(batch.centre, seg, T)  # per-track origin keeps the DLT well conditioned
    c_rel = batch.centre - origin[seg]
    baseline = segment_max(np.linalg.norm(c_rel, axis=1), seg, T)
    idx, vmask = spread_views(batch.start, batch.count, config.max_views)
    vmask &= (batch.count >= config.min_observations)[:, None] & (2 * baseline >= config.min_baseline_m)[:, None]
    xs, uvs, Rs, cs = xn[idx], batch.uv[idx], batch.R_wc[idx], c_rel[idx]
    R_cw = np.swapaxes(Rs, -1, -2)

    a, b, hyp = view_pairs(vmask.sum(1), batch.track_id, config.ransac_iterations, config.max_views, config.seed)
    H = a.shape[1]
    t_ix = np.arange(T)[:, None]
    pick = np.stack([a, b], -1).reshape(T, H * 2)
    X2, ok2 = dlt(xs[t_ix, pick].reshape(T * H, 2, 2), R_cw[t_ix, pick].reshape(T * H, 2, 3, 3),
                  cs[t_ix, pick].reshape(T * H, 2, 3), np.repeat(hyp.reshape(-1, 1), 2, axis=1))
    X2, ok2 = X2.reshape(T, H, 3), ok2.reshape(T, H) & hyp
    Xc = to_camera(X2[:, :, None, :], Rs[:, None], cs[:, None])
    # consensus along the viewing lines (either side of the camera), then in front of it: the consensus
    # alone tells "consistent but behind the camera" from "inconsistent" (gates.Reject.BEHIND_CAMERA)
    err = line_error_px(intrinsics, Xc, uvs[:, None])
    fit = vmask[:, None] & ok2[..., None] & (err <= config.inlier_gate_px)
    inl = fit & (Xc[..., 2] > config.min_depth_m)
    cnt = inl.sum(-1)
    mean_err = np.where(inl, err, 0.0).sum(-1) / np.maximum(cnt, 1)
    # most inliers wins; among equals the smaller mean error (the bonus stays below one inlier)
    key = np.where(ok2, cnt + 0.5 * (1.0 - mean_err / config.inlier_gate_px), -1.0)
    best_inl = inl[np.arange(T), np.argmax(key, axis=1)]  # H >= 1: ransac_iterations is at least 1

    X, ok = dlt(xs, R_cw, cs, best_inl)  # re-triangulation on all inliers of the best hypothesis
    Xc_o = to_camera(X[seg], batch.R_wc, c_rel)
    err_o = reprojection_px(intrinsics, Xc_o, batch.uv)
    inlier = ok[seg] & (err_o <= config.inlier_gate_px) & (Xc_o[:, 2] > config.min_depth_m)
    n_inl = np.bincount(seg, weights=inlier, minlength=T).astype(np.int64)
    med = segment_median(err_o, seg, T, inlier)
    rng = segment_median(np.linalg.norm(Xc_o, axis=1), seg, T, inlier)
    par = max_parallax_deg(X, cs, vmask & inlier[idx])
    code = verdict(config, n_obs=batch.count, baseline_m=baseline, any_hypothesis=ok2.any(1),
                   point_ok=ok, behind_support=fit.sum(-1).max(1) >= config.min_inliers,
                   n_inliers=n_inl, parallax_deg=par, range_m=rng, median_px=med)
    return BatchResult(batch.track_id, X + origin, batch.count, n_inl, par, med, rng, code, inlier,
                       np.where(np.isfinite(err_o), err_o, np.nan))
