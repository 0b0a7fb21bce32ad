"""Reprojection residuals of observations through given poses and landmarks (pinhole, no distortion).

For observation ``(track k, frame i, u, v)`` the residual is the pixel distance between ``(u, v)`` and the
projection of landmark ``X_k`` through the camera-to-ENU pose of frame ``i``
(:func:`stages.common.projection.reprojection_px`, the rule refine's diagnostics use): a landmark behind
the camera has an infinite residual, counted above every threshold and left out of the moments.
Observations whose landmark or frame pose is missing are left out (and counted as ``skipped``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.types import Intrinsics
from stages.common.poses import Poses


@dataclass(frozen=True)
class Residuals:
    """Residuals [px] of the usable observations (``inf`` behind the camera) and how many were left out."""

    px: np.ndarray
    skipped: int

    def stats(self) -> dict:
        """mean / median / p90 / p95 [px] of the finite residuals and the share of all above 5 and 10 px
        (the paper's section 4.2 figures)."""
        r = self.px
        f = r[np.isfinite(r)]
        if len(f) == 0:
            return {"n": int(len(r)), "skipped": self.skipped}
        return {"n": int(len(r)), "skipped": self.skipped, "mean_px": float(f.mean()),
                "median_px": float(np.median(f)), "p90_px": float(np.percentile(f, 90)),
                "p95_px": float(np.percentile(f, 95)), "share_over_5px": float((r > 5).mean()),
                "share_over_10px": float((r > 10).mean())}


def _lookup(keys: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(keys, kind="stable")
    pos = np.clip(np.searchsorted(keys[order], query), 0, max(len(keys) - 1, 0))
    found = (keys[order][pos] == query) if len(keys) else np.zeros(len(query), bool)
    return order[pos], found


def reprojection(observations: pa.Table, landmarks: pa.Table, poses: pa.Table, intr: Intrinsics) -> Residuals:
    """Residuals of ``observations`` through ``landmarks`` (track_id, x/y/z_m) and ``poses`` (a pose table)."""
    if observations.num_rows == 0 or landmarks.num_rows == 0 or poses.num_rows == 0:
        return Residuals(np.zeros(0), observations.num_rows)
    li, lok = _lookup(landmarks.column("track_id").to_numpy(), observations.column("track_id").to_numpy())
    cams = Poses.from_table(poses)
    pi, pok = cams.rows(observations.column("frame_id").to_numpy())
    ok = lok & pok
    li, pi = li[ok], pi[ok]
    X = np.stack([landmarks.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)[li]
    uv = np.stack([observations.column(c).to_numpy().astype(float) for c in ("u_px", "v_px")], 1)[ok]
    return Residuals(cams.reprojection_px(intr, X, uv, pi), int(observations.num_rows - ok.sum()))
