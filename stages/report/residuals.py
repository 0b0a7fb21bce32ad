"""Reprojection residuals of observations through given poses and landmarks (pinhole, no distortion).

For observation ``(track k, frame i, u, v)``: ``p = R_i^T (X_k - C_i)``,
predicted ``(fx p_x / p_z + cx, fy p_y / p_z + cy)``, residual the Euclidean
distance to ``(u, v)`` [px]. Observations whose landmark or frame is missing,
or whose landmark is behind the camera, are left out (and counted).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.types import Intrinsics, quat_to_matrix


@dataclass(frozen=True)
class Residuals:
    """Residuals [px] of the usable observations and how many were left out."""

    px: np.ndarray
    skipped: int

    def stats(self) -> dict:
        """mean / median / p90 / p95 [px] and the share above 5 and 10 px (the paper's section 4.2 figures)."""
        r = self.px
        if len(r) == 0:
            return {"n": 0, "skipped": self.skipped}
        return {"n": int(len(r)), "skipped": self.skipped, "mean_px": float(r.mean()),
                "median_px": float(np.median(r)), "p90_px": float(np.percentile(r, 90)),
                "p95_px": float(np.percentile(r, 95)), "share_over_5px": float((r > 5).mean()),
                "share_over_10px": float((r > 10).mean())}


def _lookup(keys: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(keys, kind="stable")
    pos = np.clip(np.searchsorted(keys[order], query), 0, max(len(keys) - 1, 0))
    found = (keys[order][pos] == query) if len(keys) else np.zeros(len(query), bool)
    return order[pos], found


def reprojection(observations: pa.Table, landmarks: pa.Table, poses: pa.Table, intr: Intrinsics) -> Residuals:
    """Residuals of ``observations`` through ``landmarks`` (track_id, x/y/z_m) and ``poses`` (frame_id, pose)."""
    if observations.num_rows == 0 or landmarks.num_rows == 0 or poses.num_rows == 0:
        return Residuals(np.zeros(0), observations.num_rows)
    li, lok = _lookup(landmarks.column("track_id").to_numpy(), observations.column("track_id").to_numpy())
    pi, pok = _lookup(poses.column("frame_id").to_numpy(), observations.column("frame_id").to_numpy())
    ok = lok & pok
    li, pi = li[ok], pi[ok]
    X = np.stack([landmarks.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)[li]
    C = np.stack([poses.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)[pi]
    R = quat_to_matrix(np.stack([poses.column(c).to_numpy() for c in ("qx", "qy", "qz", "qw")], 1)[pi])
    p = np.einsum("nji,nj->ni", R, X - C)
    front = p[:, 2] > 1e-6
    p = p[front]
    u = observations.column("u_px").to_numpy().astype(float)[ok][front]
    v = observations.column("v_px").to_numpy().astype(float)[ok][front]
    du = intr.fx * p[:, 0] / p[:, 2] + intr.cx - u
    dv = intr.fy * p[:, 1] / p[:, 2] + intr.cy - v
    return Residuals(np.hypot(du, dv), int(observations.num_rows - front.sum()))
