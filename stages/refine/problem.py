"""The refinement problem as arrays: frames with their fused pose and ENU prior, landmarks, observations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.errors import InputDataError
from schemas.types import Intrinsics
from stages.common.poses import Poses


UNKNOWN_STATUS = -128
"""``prior_status`` of a prior whose fixes' status is unknown"""


@dataclass(frozen=True)
class Problem:
    """Everything the factor graph is built from, in the ENU frame.

    Frames ``(F,)`` in frame-id order: ``frame_id``, ``stamp_ns``, fused camera-to-ENU pose ``R`` ``(F, 3, 3)``
    and ``t`` ``(F, 3)`` [m], ENU translation prior ``prior`` ``(F, 3)`` [m] (NaN rows: no prior).
    Landmarks ``(L,)``: ``landmark_id`` (track id) and DLT point ``point`` ``(L, 3)`` [m].
    Observations ``(M,)``: ``obs_frame`` and ``obs_landmark`` (row indices) and ``uv`` ``(M, 2)`` [px].
    What the receiver said of each prior: ``prior_sigma`` ``(F, 2)`` horizontal and vertical standard
    deviation [m] (NaN: not reported) and ``prior_status`` ``(F,)`` NavSatStatus.status (-128: unknown);
    None when the poses table says nothing of them.
    """

    intrinsics: Intrinsics
    frame_id: np.ndarray
    stamp_ns: np.ndarray
    R: np.ndarray
    t: np.ndarray
    prior: np.ndarray
    landmark_id: np.ndarray
    point: np.ndarray
    obs_frame: np.ndarray
    obs_landmark: np.ndarray
    uv: np.ndarray
    prior_sigma: np.ndarray | None = None
    prior_status: np.ndarray | None = None
    box_px: np.ndarray | None = None
    """``(M,)`` each observation's box size, the geometric mean of its width and height [px] (None: unknown)"""
    obs_row: np.ndarray | None = None
    """``(M,)`` each observation's row in the observations table the problem was built from (None: unknown)"""
    detected: np.ndarray | None = None
    """``(M,)`` each observation's box came from the detector (False: the tracker carried it on without a
    detection); None: unknown"""

    @property
    def n_frames(self) -> int:
        return len(self.frame_id)

    @property
    def n_landmarks(self) -> int:
        return len(self.landmark_id)


def _col(t: pa.Table, name: str, dtype=np.float64) -> np.ndarray:
    return t.column(name).to_numpy(zero_copy_only=False).astype(dtype)


def build_problem(frame_poses: pa.Table, camera: pa.Table, landmarks_init: pa.Table, observations: pa.Table,
                  *, inliers_only: bool, tracks: pa.Table | None = None) -> tuple[Problem, dict]:
    """Arrays of the refinement problem and a record of what was left out and why.

    Frames with a non-finite pose are left out (with their observations); landmarks are the accepted rows
    of ``landmarks_init``; observations of other landmarks, of left-out frames, non-finite ones and (with
    ``inliers_only``) RANSAC outliers give no factor. With the tracker's ``tracks`` (schemas.perception.TRACKS)
    each observation knows whether its box was a detection (:attr:`Problem.detected`).
    """
    fid = _col(frame_poses, "frame_id", np.int64)
    if len(np.unique(fid)) != len(fid):
        dup = np.unique(fid[np.r_[False, np.diff(np.sort(fid)) == 0]])
        raise InputDataError(f"frame_poses: column 'frame_id' repeats value(s) {dup[:5].tolist()}; one pose per frame")
    poses = Poses.from_table(frame_poses)
    prior = np.stack([_col(frame_poses, c) for c in ("prior_x_m", "prior_y_m", "prior_z_m")], 1).reshape(-1, 3)
    prior = prior[poses.table_row]
    prior[~np.isfinite(prior).all(1)] = np.nan
    sigma = np.stack([_col(frame_poses, c) for c in ("prior_sigma_h_m", "prior_sigma_u_m")], 1).reshape(-1, 2)
    prior_status = frame_poses.column("prior_status").fill_null(UNKNOWN_STATUS).to_numpy().astype(np.int64)

    status = np.asarray(landmarks_init.column("status").to_pylist(), dtype=object)
    lm_all = _col(landmarks_init, "track_id", np.int64)
    pts = np.stack([_col(landmarks_init, c) for c in ("x_m", "y_m", "z_m")], 1).reshape(-1, 3)
    acc = (status == "accepted") & np.isfinite(pts).all(1)
    lm_order = np.argsort(lm_all[acc], kind="stable")
    lm_id, point = lm_all[acc][lm_order], pts[acc][lm_order]

    o_tid, o_fid = _col(observations, "track_id", np.int64), _col(observations, "frame_id", np.int64)
    uv = np.stack([_col(observations, "u_px"), _col(observations, "v_px")], 1).reshape(-1, 2)
    box = np.sqrt(np.clip(_col(observations, "w_px") * _col(observations, "h_px"), 0.0, None))
    inl = observations.column("inlier").to_numpy(zero_copy_only=False).astype(bool)
    fi, has_f = poses.rows(o_fid)
    li = np.clip(np.searchsorted(lm_id, o_tid), 0, max(len(lm_id) - 1, 0))
    has_l = (lm_id[li] == o_tid) if len(lm_id) else np.zeros(len(o_tid), bool)
    use = has_f & has_l & np.isfinite(uv).all(1) & (inl | (not inliers_only))
    dropped = {
        "frames_non_finite_pose": int(len(poses.dropped_frame_id)),
        "frames_non_finite_pose_ids": poses.dropped_frame_id[:20].tolist(),
        "frames_without_prior": int(np.isnan(prior).any(1).sum()),
        "observations_unknown_landmark": int((~has_l).sum()),
        "observations_frame_without_pose": int((has_l & ~has_f).sum()),
        "observations_outlier": int((has_l & has_f & ~inl).sum()) if inliers_only else 0,
        "observations_non_finite": int((has_l & has_f & ~np.isfinite(uv).all(1)).sum()),
    }
    return Problem(Intrinsics.from_camera_table(camera), poses.frame_id, poses.stamp_ns, poses.R_wc, poses.centre,
                   prior, lm_id, point, fi[use].astype(np.int64), li[use].astype(np.int64), uv[use],
                   sigma[poses.table_row], prior_status[poses.table_row], box[use], np.flatnonzero(use),
                   detected_boxes(observations, tracks)[use] if tracks is not None else None), dropped


def detected_boxes(observations: pa.Table, tracks: pa.Table) -> np.ndarray:
    """``(M,)``: each observation's box is a detection in the tracker's table (the row with the same
    ``(track_id, frame_id)`` has ``source`` 'detected'); False where the tracker carried the box on without
    one, or no row has it."""
    t_tid, t_fid, o_tid, o_fid = (_col(t, c, np.int64) for t in (tracks, observations) for c in ("track_id", "frame_id"))
    span = int(max(t_fid.max(initial=0), o_fid.max(initial=0))) + 1
    tk, ok = t_tid * span + t_fid, o_tid * span + o_fid
    order = np.argsort(tk, kind="stable")
    if not len(tk):
        return np.zeros(len(ok), bool)
    i = np.clip(np.searchsorted(tk[order], ok), 0, len(tk) - 1)
    src = np.asarray(tracks.column("source").to_numpy(zero_copy_only=False) == "detected")
    return (tk[order][i] == ok) & src[order][i]
