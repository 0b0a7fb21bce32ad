"""Assembling the ``poses_refined`` and ``landmarks_refined`` artifacts."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from schemas import landmarks as ls
from schemas.types import matrix_to_quat
from stages.common.segments import segment_median
from stages.refine.diagnostics import pose_corrections
from stages.refine.problem import Problem
from stages.refine.state import State


def poses_table(p: Problem, before: State, after: State) -> pa.Table:
    """Refined camera-to-ENU pose of every frame in the problem, with its change from the fused pose."""
    dt, dr = pose_corrections(before, after)
    q = matrix_to_quat(after.R) if p.n_frames else np.zeros((0, 4))
    return ls.POSES_REFINED.table({
        "frame_id": p.frame_id, "stamp_ns": p.stamp_ns, "x_m": after.t[:, 0], "y_m": after.t[:, 1],
        "z_m": after.t[:, 2], "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3], "dt_m": dt, "dr_deg": dr,
    }, where="refine poses_refined")


def _median_px(p: Problem, err: np.ndarray) -> pa.Array:
    # NaN (no observation) is kept as a value, not a null: the column is not nullable
    m = segment_median(err, p.obs_landmark, p.n_landmarks, np.isfinite(err))
    return pa.array(m, type=pa.float64()).cast(pa.float32())


def landmarks_table(p: Problem, after: State, cov: np.ndarray, err_before: np.ndarray,
                    err_after: np.ndarray) -> pa.Table:
    """Refined landmarks with marginal covariance [m^2] and median reprojection error before/after [px]."""
    return ls.LANDMARKS_REFINED.table({
        "track_id": p.landmark_id, "x_m": after.X[:, 0], "y_m": after.X[:, 1], "z_m": after.X[:, 2],
        "cov_m2": cov.reshape(-1, 9), "n_obs": np.bincount(p.obs_landmark, minlength=p.n_landmarks).astype(np.int32),
        "reproj_before_px": _median_px(p, err_before), "reproj_after_px": _median_px(p, err_after),
    }, where="refine landmarks_refined")


def observations_table(observations: pa.Table, before: Problem, after: Problem) -> pa.Table:
    """``observations`` under the ids of the landmarks of ``after`` (the problems share their observation rows):
    each row of the problem under the id of the landmark that holds it after association (merged, or split off
    as a new landmark); the other rows of a landmark of ``before`` (RANSAC outliers, frames without a pose)
    under its own id while a landmark has it, else under the id of the landmark its first observation joined;
    other rows unchanged."""
    old = before.landmark_id[before.obs_landmark]
    ids, first = np.unique(old, return_index=True)
    target = after.landmark_id[after.obs_landmark][first]
    target = np.where(np.isin(ids, after.landmark_id), ids, target)
    tid = observations.column("track_id").to_numpy()
    i = np.clip(np.searchsorted(ids, tid), 0, max(len(ids) - 1, 0))
    hit = (ids[i] == tid) if len(ids) else np.zeros(len(tid), bool)
    out = np.where(hit, target[i] if len(ids) else tid, tid)
    if after.obs_row is not None:
        out[after.obs_row] = after.landmark_id[after.obs_landmark]
    field = observations.schema.field("track_id")
    return observations.set_column(observations.schema.get_field_index("track_id"), field,
                                   pa.array(out, type=field.type))
