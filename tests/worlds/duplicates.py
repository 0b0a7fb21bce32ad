"""A refinement world with second landmarks of one apple and touching neighbours, for refine's association.

Second landmarks: a track that breaks in the middle (hidden for a while, a new track id after) and a
detection split in two boxes (a second track 1-2 px beside the first, at the same time). Touching
neighbours: a second apple one 8 cm fruit diameter from the first, along the row, up or behind.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyarrow as pa
from scipy.spatial.transform import Rotation

from stages.triangulate import TriangulateConfig, triangulate
from tests.worlds.refine import smooth_jitter
from tests.worlds.triangulate import K, camera_table, frame_poses_table, project, tracks_table, wavy_poses

N_SINGLE = 24
"""apples with one landmark each, plus a touching neighbour for the first N_PARTNERS of them"""
N_PARTNERS = 8
SPLIT = range(0, 16, 2)
"""apples whose track breaks in the middle (two landmarks, disjoint in time)"""
DOUBLE = range(1, 9, 2)
"""apples followed by two tracks at once (a detection split in two boxes, centres 1-2 px apart)"""


class DuplicatesWorld(NamedTuple):
    """True apples ``X (N, 3)`` [m, ENU], the fused ``frame_poses``, the triangulate outputs ``tri`` and the
    apple (row of ``X``) of every track id."""

    X: np.ndarray
    frame_poses: pa.Table
    tri: dict
    apple_of: dict[int, int]


def apples_along(rng, n: int, length: float, margin: float) -> np.ndarray:
    """``n`` apples ``(n, 3)`` [m] about 2 m beside a path of ``length`` along x, away from its ends by
    ``margin`` of it, 1-2 m up."""
    return np.stack([rng.uniform(margin * length, (1 - margin) * length, n), 2.0 + rng.uniform(-0.2, 0.2, n),
                     1.5 + rng.uniform(-0.5, 0.5, n)], 1)


def drifting_fused_poses(rng, R: np.ndarray, C: np.ndarray) -> pa.Table:
    """FRAME_POSES rows of the true poses ``R``, ``C`` with a smooth drift (8 cm, 1 deg) plus jitter (2 cm,
    0.35 deg) over a few frames, as in the refine worlds, and ENU priors 2 cm about the true centres."""
    n_frames = len(C)
    s = np.linspace(0.0, 1.0, n_frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, (1, 3))
    dC = 0.08 * np.sin(2 * np.pi * 0.7 * s + phase) + smooth_jitter(rng, n_frames, 0.02)
    drot = (np.radians(1.0) * np.sin(2 * np.pi * 0.5 * s + phase[:, ::-1])
            + smooth_jitter(rng, n_frames, np.radians(0.35)))
    return frame_poses_table(Rotation.from_rotvec(drot).as_matrix() @ R, C + dC, C + rng.normal(0, 0.02, C.shape))


def duplicates_world(seed: int = 3) -> DuplicatesWorld:
    """90 frames along a swaying path (wavy_poses(90, 0.04, 0.15, 8.0)); 1 px pixel noise; the fused poses
    drift and jitter as in tests.worlds.refine; triangulation's de-duplication off."""
    rng = np.random.default_rng(seed)
    n_frames = 90
    R, C = wavy_poses(n_frames, 0.04, 0.15, 8.0)
    length = (n_frames - 1) * 0.04
    X = apples_along(rng, N_SINGLE, length, 0.15)
    # touching neighbours, centres one 8 cm fruit diameter apart: along the row, up, or behind (in depth)
    dirs = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0], [0.6, 0.8, 0]])
    X = np.vstack([X, X[:N_PARTNERS] + 0.08 * dirs[np.arange(N_PARTNERS) % len(dirs)]])
    uv, z = project(R, C, X)
    inside = (z > 0) & (uv[..., 0] > 0) & (uv[..., 0] < K.width) & (uv[..., 1] > 0) & (uv[..., 1] < K.height)
    f, a = np.nonzero(inside)
    order = np.lexsort((f, a))
    f, a = f[order], a[order]
    obs = uv[f, a] + rng.normal(0.0, 1.0, (len(f), 2))
    tid = a.copy()
    keep = np.ones(len(f), bool)
    for k in SPLIT:
        rows = np.flatnonzero(a == k)
        n = len(rows)
        keep[rows[int(0.4 * n):int(0.6 * n)]] = False  # hidden for a while: the track ends, a new one starts
        tid[rows[int(0.6 * n):]] = 1000 + k
    extra_f, extra_a, extra_uv, extra_t = [], [], [], []
    for k in DOUBLE:
        rows = np.flatnonzero(a == k)
        extra_f.append(f[rows])
        extra_a.append(a[rows])
        extra_uv.append(uv[f[rows], k] + np.array([1.5, -1.0]) + rng.normal(0.0, 1.0, (len(rows), 2)))
        extra_t.append(np.full(len(rows), 2000 + k))
    f = np.concatenate([f[keep], *extra_f])
    a = np.concatenate([a[keep], *extra_a])
    obs = np.vstack([obs[keep], *extra_uv])
    tid = np.concatenate([tid[keep], *extra_t])
    tracks = tracks_table(tid, f, obs, z[f, a])
    fp = drifting_fused_poses(rng, R, C)
    # triangulation's own de-duplication off: this test is about refine's association
    tri = triangulate(tracks, fp, camera_table(), config=TriangulateConfig(dedup=False))
    apple_of = dict(zip(tid.tolist(), a.tolist()))
    return DuplicatesWorld(X, fp, tri, apple_of)
