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


@dataclass
class TwoRowWorld:
    """Two passes, each along its own row: pass 1 (frames ``< n``) at y = 0 looking north at a wall at
    y = 2 m, pass 2 at y = ``row_spacing_m`` looking north at the next row's wall. True poses ``R``, ``C``,
    apples ``X`` (row 1 first), their ``row`` (0 or 1) and the stage's inputs."""

    R: np.ndarray
    C: np.ndarray
    X: np.ndarray
    row: np.ndarray
    frame_poses: pa.Table
    camera: pa.Table
    landmarks_init: pa.Table
    observations: pa.Table


def _renumbered(tracks: pa.Table, track_offset: int, frame_offset: int) -> pa.Table:
    """``tracks`` with ``track_offset`` added to every track id and ``frame_offset`` to every frame id."""
    for name, offset in (("track_id", track_offset), ("frame_id", frame_offset)):
        i = tracks.schema.get_field_index(name)
        field = tracks.schema.field(name)
        tracks = tracks.set_column(i, field, pa.array(tracks.column(name).to_numpy() + offset, type=field.type))
    return tracks


def two_row_world(n_frames: int = 60, n_apples: int = 30, row_spacing_m: float = 3.5, noise_px: float = 0.5,
                  drift_m: float = 0.05, prior_sigma_m: float = 0.02, seed: int = 0) -> TwoRowWorld:
    """Each pass is a :func:`row_world` of its own apples; the second is moved by ``row_spacing_m`` north with
    its wall, which leaves its pixels unchanged. Fused centres are the true ones plus a smooth error of
    ``drift_m``; fused rotations are true; priors are the true centres plus white noise."""
    shift = np.array([0.0, row_spacing_m, 0.0])
    w1, w2 = (row_world(n_frames=n_frames, n_apples=n_apples, step_m=0.06, noise_px=noise_px, seed=seed + k)
              for k in (0, 1))
    R, C = np.concatenate([w1.R, w2.R]), np.concatenate([w1.C, w2.C + shift])
    X = np.concatenate([w1.X, w2.X + shift])
    tracks = pa.concat_tables([w1.tracks, _renumbered(w2.tracks, track_offset=n_apples, frame_offset=n_frames)])
    rng = np.random.default_rng(seed + 200)
    C_f = C + smooth_jitter(rng, len(C), drift_m, frames=20)
    prior = C + rng.normal(0.0, prior_sigma_m, C.shape)
    fp = frame_poses_table(R, C_f, prior)
    tri = triangulate(tracks, fp, w1.camera, config=TriangulateConfig(dedup=False))
    row = np.r_[np.zeros(n_apples, np.int64), np.ones(n_apples, np.int64)]
    return TwoRowWorld(R, C, X, row, fp, w1.camera, tri["landmarks_init"], tri["observations_init"])


@dataclass
class DriftWorld:
    """True poses ``R``, ``C``; fused poses with the true rotations and the centres ``C_fused`` (drifting);
    priors at the true centres plus 2 cm noise, reported by an RTK receiver (2 cm / 4 cm, status 2)."""

    R: np.ndarray
    C: np.ndarray
    C_fused: np.ndarray
    frame_poses: pa.Table
    camera: pa.Table
    landmarks_init: pa.Table
    observations: pa.Table


def drifting_positions_world(n_frames: int = 150, step_m: float = 0.1, drift_m: float = 0.1,
                             period_frames: int = 60, seed: int = 3) -> DriftWorld:
    """A 15 m pass along a wall of 80 apples (1 px noise, the path swaying 10 cm and 3 deg) whose fused
    rotations are exact and whose fused centres drift by ``drift_m`` per axis with a period of
    ``period_frames`` frames (the twin's fused error: a drift of tens of cm over seconds)."""
    w = row_world(n_frames=n_frames, n_apples=80, step_m=step_m, noise_px=1.0, seed=seed, sway_m=0.1, sway_deg=3.0)
    phase = 2 * np.pi * np.arange(n_frames) / period_frames
    C_f = w.C + drift_m * np.stack([np.sin(phase + 1.0), np.sin(phase), np.cos(phase)], 1)
    prior = w.C + np.random.default_rng(seed + 1).normal(0.0, 0.02, w.C.shape)
    fp = frame_poses_table(w.R, C_f, prior)
    for name, value in (("prior_sigma_h_m", 0.02), ("prior_sigma_u_m", 0.04), ("prior_status", 2)):
        field = fp.schema.field(name)
        fp = fp.set_column(fp.schema.get_field_index(name), field, pa.array(np.full(n_frames, value), type=field.type))
    tri = triangulate(w.tracks, fp, w.camera, config=TriangulateConfig())
    return DriftWorld(w.R, w.C, C_f, fp, w.camera, tri["landmarks_init"], tri["observations_init"])
