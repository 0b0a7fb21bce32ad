"""Summary statistics of a generated recording: pose errors, reprojection errors, fruit visibility."""

from __future__ import annotations

import numpy as np

from sim.transforms import angle_between

VISIBLE_FRAME_BINS = (0, 1, 5, 10, 20, 50, 100)
"""lower edges of the per-apple visible-frame-count histogram"""


def _dist(x: np.ndarray, prefix: str, unit: str) -> dict:
    x = np.asarray(x, float)
    if not len(x):
        return {f"{prefix}_n": 0}
    return {f"{prefix}_mean_{unit}": float(x.mean()), f"{prefix}_median_{unit}": float(np.median(x)),
            f"{prefix}_p90_{unit}": float(np.percentile(x, 90)), f"{prefix}_p95_{unit}": float(np.percentile(x, 95)),
            f"{prefix}_max_{unit}": float(x.max()), f"{prefix}_n": int(len(x))}


def pose_errors(T_true: np.ndarray, T_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation error norms [m] and rotation error angles [deg] of ``T_est`` against ``T_true`` ``(N, 4, 4)``."""
    dt = np.linalg.norm(T_est[:, :3, 3] - T_true[:, :3, 3], axis=1)
    dr = np.degrees(angle_between(T_true[:, :3, :3], T_est[:, :3, :3]))
    return dt, dr


def pose_error_stats(T_true: np.ndarray, T_est: np.ndarray) -> dict:
    dt, dr = pose_errors(T_true, T_est)
    return {**_dist(dt, "dt", "m"), **_dist(dr, "dR", "deg")}


def reprojection_stats(err_px: np.ndarray) -> dict:
    """Distribution of reprojection errors [px], with the shares above 5 and 10 px (the paper's diagnostics)."""
    e = np.asarray(err_px, float)
    out = _dist(e, "reproj", "px")
    if len(e):
        out["share_gt_5px"] = float((e > 5).mean())
        out["share_gt_10px"] = float((e > 10).mean())
    return out


def visibility_stats(n_visible: np.ndarray, fruit_row: np.ndarray) -> dict:
    """Share of apples never labelled in any frame and the distribution of per-apple labelled-frame counts."""
    n = np.asarray(n_visible)
    out: dict = {"apples": int(len(n))}
    if not len(n):
        return out
    out["share_never_visible"] = float((n == 0).mean())
    f = n[np.asarray(fruit_row, bool)]
    if len(f):
        out["share_never_visible_fruit_rows"] = float((f == 0).mean())
    seen = n[n > 0]
    if len(seen):
        out.update({"visible_frames_mean": float(seen.mean()), "visible_frames_median": float(np.median(seen)),
                    "visible_frames_p10": float(np.percentile(seen, 10)),
                    "visible_frames_p90": float(np.percentile(seen, 90)), "visible_frames_max": int(seen.max())})
    edges = list(VISIBLE_FRAME_BINS) + [np.inf]
    hist = {}
    for lo, hi in zip(edges[:-1], edges[1:]):
        label = f"{lo}" if hi == lo + 1 else (f"{lo}+" if np.isinf(hi) else f"{lo}-{int(hi) - 1}")
        hist[label] = int(((n >= lo) & (n < hi)).sum())
    out["visible_frames_histogram"] = hist
    return out


def dlt_reprojection(apple: np.ndarray, frame: np.ndarray, uv: np.ndarray, T_wc: np.ndarray, K: np.ndarray,
                     min_views: int = 5, max_views: int = 24) -> np.ndarray:
    """Reprojection errors [px] of points triangulated (linear DLT) from the true image positions ``uv``.

    Each apple's labelled observations (``apple``, ``frame``, ``uv`` ``(N, 2)``) are triangulated through
    the poses ``T_wc[frame]`` (the fused ones: what the pipeline starts from) using at most ``max_views``
    evenly spread views; every observation of apples with at least ``min_views`` is then reprojected. This
    is the inconsistency a bundle adjustment sees before refinement (the paper's 40 px), as opposed to the
    error against the true centres, part of which a consistent pose offset hides.
    """
    apple = np.asarray(apple)
    order = np.lexsort((frame, apple))
    apple, frame, uv = apple[order], np.asarray(frame)[order], np.asarray(uv, float)[order]
    T_cw = np.linalg.inv(T_wc)
    P_all = np.einsum("ij,njk->nik", K, T_cw[:, :3, :])
    ids, start, count = np.unique(apple, return_index=True, return_counts=True)
    errs = []
    for s, n in zip(start[count >= min_views], count[count >= min_views]):
        f = frame[s:s + n]
        z = uv[s:s + n]
        pick = np.unique(np.linspace(0, n - 1, min(n, max_views)).round().astype(int))
        P = P_all[f[pick]]
        A = np.concatenate([z[pick, 0:1] * P[:, 2] - P[:, 0], z[pick, 1:2] * P[:, 2] - P[:, 1]])
        X = np.linalg.svd(A)[2][-1]
        if abs(X[3]) < 1e-12:
            continue
        Xh = X / X[3]
        proj = P_all[f] @ Xh
        ok = proj[:, 2] > 0
        errs.append(np.linalg.norm(proj[ok, :2] / proj[ok, 2:3] - z[ok], axis=1))
    return np.concatenate(errs) if errs else np.zeros(0)
