"""Evaluation of a refinement against the synthetic twin's truth (schemas.ground_truth).

Landmark position error (landmarks matched one-to-one to true apples, nearest first, within
``truth_match_radius_m``), pose APE with ``evo`` (fused and refined against the true camera poses, same
frame, no alignment), and the landmark count against the true apples labelled in at least
``truth_min_frames`` frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from schemas.ground_truth import read_scene, read_truth
from schemas.reports.common import GeodeticOrigin
from schemas.reports.georef import GeorefReport
from schemas.types import matrix_to_quat, quat_to_matrix
from stages.refine.config import RefineConfig
from stages.refine.diagnostics import distribution
from stages.refine.problem import Problem
from stages.refine.state import State


def truth_to_run_enu(xyz: np.ndarray, scene: dict, origin: GeodeticOrigin | None) -> np.ndarray:
    """Truth ENU points ``(N, 3)`` (scene origin) in the run's ENU frame (the georef ``origin``); unchanged
    without one (the frames are then assumed equal)."""
    if origin is None:
        return xyz
    import pymap3d

    so = scene["origin"]
    lat, lon, h = pymap3d.enu2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2], so["latitude_deg"], so["longitude_deg"],
                                       so["altitude_m"])
    e, n, u = pymap3d.geodetic2enu(lat, lon, h, origin.latitude_deg, origin.longitude_deg, origin.altitude_m)
    return np.stack([e, n, u], 1)


def match(points: np.ndarray, truth: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches (closest pairs first) of ``points`` to ``truth`` within ``radius_m``: index
    arrays ``(K,)`` into each."""
    if not len(points) or not len(truth):
        return np.zeros(0, int), np.zeros(0, int)
    k = min(8, len(truth))
    d, j = cKDTree(truth).query(points, k=k, distance_upper_bound=radius_m)
    d, j = d.reshape(len(points), k), j.reshape(len(points), k)
    i = np.repeat(np.arange(len(points)), k)
    d, j = d.ravel(), j.ravel()
    ok = np.isfinite(d)
    order = np.argsort(d[ok], kind="stable")
    pi, tj = i[ok][order], j[ok][order]
    used_p = np.zeros(len(points), bool)
    used_t = np.zeros(len(truth), bool)
    keep = np.zeros(len(pi), bool)
    for n, (a, b) in enumerate(zip(pi.tolist(), tj.tolist())):
        if not used_p[a] and not used_t[b]:
            used_p[a] = used_t[b] = keep[n] = True
    return pi[keep], tj[keep]


def _landmarks(before: np.ndarray, after: np.ndarray, apples: np.ndarray, radius: float) -> dict:
    """Matched error of the initial and refined points, and of the landmarks that match the same apple
    both times (a paired before/after comparison)."""
    out = {}
    pairs = {}
    for name, pts in (("initial", before), ("refined", after)):
        i, j = match(pts, apples, radius)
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
    poses = read_truth(truth, "camera_poses")
    origin = georef.origin if georef is not None else None
    axyz = truth_to_run_enu(np.stack([apples.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), scene, origin)
    seen = apples.column("n_frames_visible").to_numpy() >= config.truth_min_frames
    fid = poses.column("frame_id").to_numpy()
    txyz = truth_to_run_enu(np.stack([poses.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), scene, origin)
    tq = np.stack([poses.column(c).to_numpy() for c in ("qx", "qy", "qz", "qw")], 1)
    common, ip, it = np.intersect1d(p.frame_id, fid, return_indices=True)
    out: dict = {"frame": "run ENU (georef origin)" if origin is not None else "truth ENU assumed equal",
                 "frames_compared": int(len(common))}
    offset = float(np.median(np.linalg.norm(before.t[ip] - txyz[it], axis=1))) if len(common) else float("nan")
    out["median_fused_offset_m"] = offset
    if not len(common) or not offset <= config.truth_max_offset_m:
        out["skipped"] = (f"truth and run frames differ: median fused-to-true camera distance {offset:.2f} m > "
                          f"refine.truth_max_offset_m {config.truth_max_offset_m} m (pass the georef report)")
        return out
    Rt = quat_to_matrix(tq[it])
    stamps = p.stamp_ns[ip] * 1e-9
    out["poses"] = {"fused": _ape(stamps, (Rt, txyz[it]), (before.R[ip], before.t[ip])),
                    "refined": _ape(stamps, (Rt, txyz[it]), (after.R[ip], after.t[ip]))}
    r = config.truth_match_radius_m
    out["landmarks"] = _landmarks(before.X, after.X, axyz, r)
    out["count"] = {"landmarks": int(p.n_landmarks), "true_apples_seen": int(seen.sum()),
                    "min_frames": config.truth_min_frames, "true_apples": int(len(seen)),
                    "ratio": float(p.n_landmarks / seen.sum()) if seen.any() else float("nan")}
    return out
