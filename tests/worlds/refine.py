"""Small refinement worlds: true poses and apples, fused poses with smooth error, GNSS-like priors.

The fused trajectory is the truth displaced by a smooth error (a slow drift of ``drift_m`` and a rotation
error of ``rot_deg`` that varies along the track), as GNSS-VIO fusion leaves it; priors are the true
centres plus white noise. Observations are the true projections plus pixel noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
import pyarrow as pa
from scipy.spatial.transform import Rotation

from stages.refine.graph import Graph, landmark_key, pose_key
from stages.refine.problem import Problem
from stages.triangulate import TriangulateConfig, triangulate
from tests.worlds.triangulate import K, frame_poses_table, project, row_world


@dataclass
class RefineWorld:
    R: np.ndarray
    C: np.ndarray
    X: np.ndarray
    R_fused: np.ndarray
    C_fused: np.ndarray
    frame_poses: pa.Table
    camera: pa.Table
    tracks: pa.Table
    landmarks_init: pa.Table
    observations: pa.Table


def smooth_jitter(rng, n: int, sigma: float, frames: int = 4) -> np.ndarray:
    """White noise ``(n, 3)`` smoothed over a few frames, rescaled to standard deviation ``sigma``."""
    k = np.ones(frames) / frames
    x = np.stack([np.convolve(rng.normal(size=n + frames), k, "same")[:n] for _ in range(3)], 1)
    return sigma * x / x.std(0)


def perturbed_world(n_frames: int = 80, n_apples: int = 40, noise_px: float = 1.0, drift_m: float = 0.08,
                    rot_deg: float = 1.0, jitter_m: float = 0.02, jitter_deg: float = 0.35,
                    prior_sigma_m: float = 0.02, seed: int = 0) -> RefineWorld:
    """Fused error = slow drift (``drift_m``, ``rot_deg``) + jitter over a few frames (``jitter_*``), like the
    twin's fusion model (sim.posenoise)."""
    w = row_world(n_frames=n_frames, n_apples=n_apples, step_m=0.04, noise_px=noise_px, seed=seed, sway_m=0.15,
                  sway_deg=8.0)
    rng = np.random.default_rng(seed + 100)
    s = np.linspace(0.0, 1.0, n_frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, (1, 3))
    dC = drift_m * np.sin(2 * np.pi * 0.7 * s + phase) + smooth_jitter(rng, n_frames, jitter_m)
    drot = np.radians(rot_deg) * np.sin(2 * np.pi * 0.5 * s + phase[:, ::-1]) + smooth_jitter(rng, n_frames,
                                                                                         np.radians(jitter_deg))
    R_f = Rotation.from_rotvec(drot).as_matrix() @ w.R
    C_f = w.C + dC
    prior = w.C + rng.normal(0, prior_sigma_m, w.C.shape)
    fp = frame_poses_table(R_f, C_f, prior)
    tri = triangulate(w.tracks, fp, w.camera, config=TriangulateConfig())
    return RefineWorld(w.R, w.C, w.X, R_f, C_f, fp, w.camera, w.tracks, tri["landmarks_init"], tri["observations_init"])


def true_problem(world) -> Problem:
    """The problem whose exact solution is the truth: true poses, true points, exact observations, priors
    at the true centres (between factors are then measured on the true trajectory)."""
    t = world.tracks
    fid, tid = t.column("frame_id").to_numpy(), t.column("track_id").to_numpy()
    uv, _ = project(world.R, world.C, world.X)
    return Problem(K, np.arange(len(world.C)), np.arange(len(world.C)) * 33_333_333, world.R.copy(), world.C.copy(),
                   world.C.copy(), np.arange(len(world.X)), world.X.copy(), fid.astype(np.int64),
                   tid.astype(np.int64), uv[fid, tid])


def perturb(graph: Graph, p: Problem, pos_m: float, rot_deg: float, point_m: float, seed: int = 0) -> Graph:
    """The same factors with initial values moved away from the truth."""
    rng = np.random.default_rng(seed)
    v = gtsam.Values()
    for i in range(p.n_frames):
        dR = Rotation.from_rotvec(np.radians(rot_deg) * rng.normal(size=3) / np.sqrt(3)).as_matrix()
        v.insert(pose_key(i), gtsam.Pose3(gtsam.Rot3(dR @ p.R[i]), p.t[i] + rng.normal(0, pos_m, 3)))
    for j in range(p.n_landmarks):
        v.insert(landmark_key(j), p.point[j] + rng.normal(0, point_m, 3))
    return Graph(graph.graph, v, graph.arrival, graph.landmark_arrival, graph.kinds, graph.n_frames)
