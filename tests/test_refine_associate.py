"""Landmark association in refine: second landmarks of one apple (a broken track, a box split in two) are
merged after the solve, distinct apples a fruit diameter apart never are, and the observations follow."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from scipy.spatial.transform import Rotation

from stages.refine import RefineConfig, refine
from stages.refine.associate import associate, union_fit
from stages.refine.problem import build_problem
from stages.refine.state import State
from stages.triangulate import TriangulateConfig, triangulate
from test_refine_world import _jitter
from test_triangulate_world import K, camera_table, frame_poses_table, project, tracks_table, wavy_poses

N_SINGLE = 24
"""apples with one landmark each, plus a touching neighbour for the first N_PARTNERS of them"""
N_PARTNERS = 8
SPLIT = range(0, 16, 2)
"""apples whose track breaks in the middle (two landmarks, disjoint in time)"""
DOUBLE = range(1, 9, 2)
"""apples followed by two tracks at once (a detection split in two boxes, centres 1-2 px apart)"""


def _world(seed: int = 3):
    rng = np.random.default_rng(seed)
    n_frames = 90
    R, C = wavy_poses(n_frames, 0.04, 0.15, 8.0)
    length = (n_frames - 1) * 0.04
    X = np.stack([rng.uniform(0.15 * length, 0.85 * length, N_SINGLE), 2.0 + rng.uniform(-0.2, 0.2, N_SINGLE),
                  1.5 + rng.uniform(-0.5, 0.5, N_SINGLE)], 1)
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
    # fused poses: smooth drift plus jitter, as in the refine worlds
    s = np.linspace(0.0, 1.0, n_frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, (1, 3))
    dC = 0.08 * np.sin(2 * np.pi * 0.7 * s + phase) + _jitter(rng, n_frames, 0.02)
    drot = np.radians(1.0) * np.sin(2 * np.pi * 0.5 * s + phase[:, ::-1]) + _jitter(rng, n_frames, np.radians(0.35))
    R_f = Rotation.from_rotvec(drot).as_matrix() @ R
    fp = frame_poses_table(R_f, C + dC, C + rng.normal(0, 0.02, C.shape))
    # triangulation's own de-duplication off: this test is about refine's association
    tri = triangulate(tracks, fp, camera_table(), config=TriangulateConfig(dedup=False))
    apple_of = dict(zip(tid.tolist(), a.tolist()))
    return X, fp, tri, apple_of


@pytest.fixture(scope="module")
def world():
    return _world()


def _refine(world, **association):
    X, fp, tri, _ = world
    # the demo's landmark prior: at the paper's 5 cm a landmark stays near its DLT point through the drifting
    # fused poses (tens of px at fx 1000 here) and cannot be judged by its residuals
    cfg = RefineConfig(landmark_prior_sigma_m=1.0, association=association)
    return refine(fp, camera_table(), tri["landmarks_init"], tri["observations"], None, config=cfg)


def test_world_has_second_landmarks_and_touching_neighbours(world):
    X, _, tri, apple_of = world
    acc = tri["landmarks_init"].filter(pa.compute.equal(tri["landmarks_init"].column("status"), "accepted"))
    assert acc.num_rows == len(X) + len(SPLIT) + len(DOUBLE)


def test_second_landmarks_merge_and_neighbours_stay_apart(world):
    X, _, _, apple_of = world
    out = _refine(world)
    lm = out["landmarks_refined"]
    # one landmark per apple: every broken and every doubled track joined its apple's landmark
    assert lm.num_rows == len(X)
    ids = lm.column("track_id").to_numpy()
    assert sorted(apple_of[int(t)] for t in ids) == list(range(len(X)))
    rep = out["refine_report"]["association"]
    assert rep["landmarks_in"] == len(X) + len(SPLIT) + len(DOUBLE) and rep["landmarks_out"] == len(X)
    assert sum(r["merged"] for r in rep["rounds"]) == len(SPLIT) + len(DOUBLE)


def test_observations_are_relabelled_to_the_landmark_they_joined(world):
    _, _, tri, apple_of = world
    out = _refine(world)
    before, after = tri["observations"], out["observations"]
    assert after.num_rows == before.num_rows
    assert after.drop(["track_id"]).equals(before.drop(["track_id"]))
    ids = set(out["landmarks_refined"].column("track_id").to_pylist())
    new = after.column("track_id").to_numpy()
    old = before.column("track_id").to_numpy()
    assert set(new.tolist()) == ids
    # a row keeps the apple it was measured on
    assert all(apple_of[int(o)] == apple_of[int(n)] for o, n in zip(old, new))


def test_no_rounds_keeps_every_landmark(world):
    X, _, tri, _ = world
    out = _refine(world, rounds=0)
    assert out["landmarks_refined"].num_rows == len(X) + len(SPLIT) + len(DOUBLE)
    assert out["observations"].equals(tri["observations"])


def test_union_fit_residuals_tell_one_apple_from_two(world):
    """A pair of landmarks of one apple fits one point to noise level; two touching apples do not."""
    X, fp, tri, apple_of = world
    p, _ = build_problem(fp, camera_table(), tri["landmarks_init"], tri["observations"], inliers_only=False)
    # the true poses and points: the state a perfect solve would reach
    lid = p.landmark_id.tolist()
    R, C = wavy_poses(90, 0.04, 0.15, 8.0)
    s = State(R, C, X[[apple_of[t] for t in lid]])
    same = [np.array([lid.index(k), lid.index(1000 + k)]) for k in SPLIT]
    touching = [np.array([lid.index(k), lid.index(N_SINGLE + k)]) for k in range(N_PARTNERS) if k not in SPLIT]
    _, med_same = union_fit(p, s, same, 48)
    _, med_two = union_fit(p, s, touching, 48)
    # 1 px noise: a median 2-D residual of ~1.2 px for one apple; 8 cm at 2 m is 40 px at fx 1000
    assert med_same.max() < 2.0
    assert med_two.max(1).min() > 5.0
    assoc = associate(p, s, RefineConfig().association)
    merged = {(e["kept"], *e["merged"]) for e in assoc.merges}
    assert all(apple_of[min(g)] == apple_of[max(g)] for g in merged)
