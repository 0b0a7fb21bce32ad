"""3D de-duplication: the same apple tracked in two passes is merged; close but distinct apples are not."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stages.triangulate import TriangulateConfig, triangulate
from stages.triangulate.duplicates import find_clusters
from tests.worlds.triangulate import camera_table, frame_poses_table, project, straight_poses, tracks_table

CFG = TriangulateConfig()
RADIUS = CFG.dedup_fraction * CFG.fruit_diameter_m


def _two_passes():
    """Pass 1 drives east over frames 0-39, pass 2 drives back west 0.5 m further south over frames 40-79."""
    R1, C1 = straight_poses(40, 0.05)
    C2 = C1[::-1] + np.array([0.0, -0.5, 0.0])
    return np.concatenate([R1, R1]), np.concatenate([C1, C2])


def _obs(R, C, X, frames, track_id, rng):
    uv, z = project(R[frames], C[frames], X[None])
    return tracks_table(np.full(len(frames), track_id), np.asarray(frames),
                        uv[:, 0] + rng.normal(0, 0.5, (len(frames), 2)), z[:, 0])


def test_same_apple_in_two_passes_is_merged_and_recorded():
    R, C = _two_passes()
    rng = np.random.default_rng(0)
    A = np.array([1.0, 2.0, 1.5])
    B, B2 = np.array([0.8, 2.1, 1.2]), np.array([0.8 + 0.6 * RADIUS, 2.1, 1.2])  # distinct, seen together
    D, E = np.array([1.2, 1.9, 1.8]), np.array([1.2 + 2.5 * RADIUS, 1.9, 1.8])  # separate passes, too far apart
    p1, p2 = list(range(5, 35)), list(range(45, 75))
    tracks = pa.concat_tables([_obs(R, C, A, p1, 0, rng), _obs(R, C, A, p2, 100, rng),
                               _obs(R, C, B, p1, 1, rng), _obs(R, C, B2, p1, 2, rng),
                               _obs(R, C, D, p1, 3, rng), _obs(R, C, E, p2, 103, rng)])
    out = triangulate(tracks, frame_poses_table(R, C), camera_table(), config=CFG)
    lm = out["landmarks_init"]
    status = dict(zip(lm.column("track_id").to_pylist(), lm.column("status").to_pylist()))
    into = dict(zip(lm.column("track_id").to_pylist(), lm.column("merged_into").to_pylist()))
    assert status == {0: "accepted", 100: "merged", 1: "accepted", 2: "accepted", 3: "accepted", 103: "accepted"}
    assert into[100] == 0 and into[0] is None
    rep = out["triangulate_report"]
    assert rep["merged"] == 1 and [(m["kept"], m["merged"]) for m in rep["merges"]] == [(0, [100])]
    assert rep["merges"][0]["spread_m"] < RADIUS
    # the survivor carries both passes' observations and is re-triangulated from them
    obs = out["observations_init"]
    frames0 = obs.filter(pa.compute.equal(obs.column("track_id"), 0)).column("frame_id").to_pylist()
    assert frames0 == p1 + p2 and 100 not in obs.column("track_id").to_pylist()
    n_obs = dict(zip(lm.column("track_id").to_pylist(), lm.column("n_obs").to_pylist()))
    assert n_obs[0] == len(p1) + len(p2)
    row = lm.column("track_id").to_pylist().index(0)
    X0 = np.array([lm.column(c)[row].as_py() for c in ("x_m", "y_m", "z_m")])
    assert np.linalg.norm(X0 - A) < 0.01


def test_clusters_need_disjoint_time_and_mutual_proximity():
    # three candidates in a line, 0.7 radius apart: 0-1 and 1-2 are close, 0-2 is not, so one pair only
    xyz = np.array([[0.0, 0, 0], [0.7 * RADIUS, 0, 0], [1.4 * RADIUS, 0, 0], [5.0, 0, 0], [5.0 + 0.1 * RADIUS, 0, 0]])
    first = np.array([0, 100, 200, 0, 10])
    last = np.array([50, 150, 250, 50, 60])  # 3 and 4 overlap in time
    cl = find_clusters(np.arange(5), xyz, first, last, np.array([10, 20, 5, 9, 9]), RADIUS)
    groups = sorted(sorted(m.tolist()) for m in cl.members)
    assert len(groups) == 1 and groups[0] in ([0, 1], [1, 2])
    # the survivor is the member with the most inliers
    assert cl.members[0][0] == 1


def test_dedup_can_be_switched_off():
    R, C = _two_passes()
    rng = np.random.default_rng(1)
    A = np.array([1.0, 2.0, 1.5])
    tracks = pa.concat_tables([_obs(R, C, A, list(range(5, 35)), 0, rng), _obs(R, C, A, list(range(45, 75)), 1, rng)])
    out = triangulate(tracks, frame_poses_table(R, C), camera_table(), config=TriangulateConfig(dedup=False))
    assert out["landmarks_init"].column("status").to_pylist() == ["accepted", "accepted"]
    assert out["triangulate_report"]["merges"] == []
