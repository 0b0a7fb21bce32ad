"""Evaluation of a refinement against the synthetic twin's truth (schemas.ground_truth).

Landmark position error (landmarks matched one-to-one to true apples, nearest first, within
``truth_match_radius_m``), pose APE with ``evo`` (fused and refined against the true camera poses, same
frame, no alignment), and the landmark count against the true apples labelled in at least
``truth_min_frames`` frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.ground_truth import read_scene, read_truth
from schemas.reports.common import GeodeticOrigin
from schemas.reports.georef import GeorefReport
from schemas.types import matrix_to_quat
from stages.common.frames import parse_origin, reframe
from stages.common.matching import greedy_match
from stages.common.poses import Poses
from stages.refine.config import RefineConfig
from stages.refine.diagnostics import distribution
from stages.refine.problem import Problem
from stages.refine.state import State


def truth_to_run_enu(xyz: np.ndarray, scene: dict, origin: GeodeticOrigin | None) -> np.ndarray:
    """Truth ENU points ``(N, 3)`` (scene origin) in the run's ENU frame (the georef ``origin``); unchanged
    without one (the frames are then assumed equal)."""
    if origin is None:
        return xyz
    return reframe(xyz, parse_origin(scene["origin"], "scene.json"), origin.as_tuple())


def _landmarks(before: np.ndarray, after: np.ndarray, apples: np.ndarray, radius: float) -> dict:
    """Matched error of the initial and refined points, and of the landmarks that match the same apple
    both times (a paired before/after comparison)."""
    out = {}
    pairs = {}
    for name, pts in (("initial", before), ("refined", after)):
        i, j = greedy_match(pts, apples, radius)
        pairs[name] = dict(zip(i.tolist(), j.tolist()))
        out[name] = {"matched": int(len(i)), "unmatched_landmarks": int(len(pts) - len(i)),
                     "error_m": distribution(np.linalg.norm(pts[i] - apples[j], axis=1))}
    both = np.array([k for k, v in pairs["initial"].items() if pairs["refined"].get(k) == v], dtype=int)
    apple = np.array([pairs["initial"][k] for k in both.tolist()], dtype=int)
    out["paired"] = {"landmarks": int(len(both)),
                     "initial_error_m": distribution(np.linalg.norm(before[both] - apples[apple], axis=1)),
                     "refined_error_m": distribution(np.linalg.norm(after[both] - apples[apple], axis=1))}
    return out


def _ape(stamps_s: np.ndarray, ref: tuple[np.ndarray, np.ndarray], est: tuple[np.ndarray, np.ndarray]) -> dict:
    from evo.core import metrics
    from evo.core.trajectory import PoseTrajectory3D

    def traj(R, t):
        q = matrix_to_quat(R)
        return PoseTrajectory3D(positions_xyz=t, orientations_quat_wxyz=q[:, [3, 0, 1, 2]], timestamps=stamps_s)

    out = {}
    for name, rel in (("translation_m", metrics.PoseRelation.translation_part),
                      ("rotation_deg", metrics.PoseRelation.rotation_angle_deg)):
        ape = metrics.APE(rel)
        ape.process_data((traj(*ref), traj(*est)))
        out[name] = {k: float(v) for k, v in ape.get_all_statistics().items()}
    return out


def evaluate(truth: Path, p: Problem, before: State, after: State, config: RefineConfig,
             georef: GeorefReport | None = None) -> dict:
    """The report's ``evaluation`` section: ``poses`` (evo APE before/after), ``landmarks`` (matched error
    of the initial and the refined points, and ``paired``: the landmarks matched to the same apple both
    times), ``count`` (landmarks vs true apples seen in enough frames), or ``skipped`` and why."""
    scene = read_scene(truth)
    apples = read_truth(truth, "apples")
    poses = Poses.from_table(read_truth(truth, "camera_poses"))
    origin = georef.origin if georef is not None else None
    axyz = truth_to_run_enu(np.stack([apples.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), scene, origin)
    seen = apples.column("n_frames_visible").to_numpy() >= config.truth_min_frames
    txyz = truth_to_run_enu(poses.centre, scene, origin)
    common, ip, it = np.intersect1d(p.frame_id, poses.frame_id, return_indices=True)
    out: dict = {"frame": "run ENU (georef origin)" if origin is not None else "truth ENU assumed equal",
                 "frames_compared": int(len(common))}
    offset = float(np.median(np.linalg.norm(before.t[ip] - txyz[it], axis=1))) if len(common) else float("nan")
    out["median_fused_offset_m"] = offset
    if not len(common) or not offset <= config.truth_max_offset_m:
        out["skipped"] = (f"truth and run frames differ: median fused-to-true camera distance {offset:.2f} m > "
                          f"refine.truth_max_offset_m {config.truth_max_offset_m} m (pass the georef report)")
        return out
    Rt = poses.R_wc[it]
    stamps = p.stamp_ns[ip] * 1e-9
    out["poses"] = {"fused": _ape(stamps, (Rt, txyz[it]), (before.R[ip], before.t[ip])),
                    "refined": _ape(stamps, (Rt, txyz[it]), (after.R[ip], after.t[ip]))}
    r = config.truth_match_radius_m
    out["landmarks"] = _landmarks(before.X, after.X, axyz, r)
    out["count"] = {"landmarks": int(p.n_landmarks), "true_apples_seen": int(seen.sum()),
                    "min_frames": config.truth_min_frames, "true_apples": int(len(seen)),
                    "ratio": float(p.n_landmarks / seen.sum()) if seen.any() else float("nan")}
    return out
