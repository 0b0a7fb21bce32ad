"""Landmark association in refine: second landmarks of one apple (a broken track, a box split in two) are
merged after the solve, distinct apples a fruit diameter apart never are, and the observations follow."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stages.refine import RefineConfig, refine
from stages.refine.duplicates import find_duplicates, union_fit
from stages.refine.problem import build_problem
from stages.refine.state import State
from tests.worlds.duplicates import DOUBLE, N_PARTNERS, N_SINGLE, SPLIT
from tests.worlds.triangulate import camera_table, wavy_poses


def _refine(world, **association):
    X, fp, tri, _ = world
    # the demo's landmark prior: at the paper's 5 cm a landmark stays near its DLT point through the drifting
    # fused poses (tens of px at fx 1000 here) and cannot be judged by its residuals
    cfg = RefineConfig(landmark_prior_sigma_m=1.0, association=association)
    return refine(fp, camera_table(), tri["landmarks_init"], tri["observations_init"], None, config=cfg)


def test_world_has_second_landmarks_and_touching_neighbours(duplicates_world):
    X, _, tri, apple_of = duplicates_world
    acc = tri["landmarks_init"].filter(pa.compute.equal(tri["landmarks_init"].column("status"), "accepted"))
    assert acc.num_rows == len(X) + len(SPLIT) + len(DOUBLE)


def test_second_landmarks_merge_and_neighbours_stay_apart(duplicates_world):
    X, _, _, apple_of = duplicates_world
    out = _refine(duplicates_world)
    lm = out["landmarks_refined"]
    # one landmark per apple: every broken and every doubled track joined its apple's landmark
    assert lm.num_rows == len(X)
    ids = lm.column("track_id").to_numpy()
    assert sorted(apple_of[int(t)] for t in ids) == list(range(len(X)))
    rep = out["refine_report"]["association"]
    assert rep["landmarks_in"] == len(X) + len(SPLIT) + len(DOUBLE) and rep["landmarks_out"] == len(X)
    assert sum(r["merged"] for r in rep["rounds"]) == len(SPLIT) + len(DOUBLE)


def test_observations_are_relabelled_to_the_landmark_they_joined(duplicates_world):
    _, _, tri, apple_of = duplicates_world
    out = _refine(duplicates_world)
    before, after = tri["observations_init"], out["observations_refined"]
    assert after.num_rows == before.num_rows
    assert after.drop(["track_id"]).equals(before.drop(["track_id"]))
    ids = set(out["landmarks_refined"].column("track_id").to_pylist())
    new = after.column("track_id").to_numpy()
    old = before.column("track_id").to_numpy()
    assert set(new.tolist()) == ids
    # a row keeps the apple it was measured on
    assert all(apple_of[int(o)] == apple_of[int(n)] for o, n in zip(old, new))


def test_no_rounds_keeps_every_landmark(duplicates_world):
    X, _, tri, _ = duplicates_world
    out = _refine(duplicates_world, rounds=0)
    assert out["landmarks_refined"].num_rows == len(X) + len(SPLIT) + len(DOUBLE)
    assert out["observations_refined"].equals(tri["observations_init"])


def test_union_fit_residuals_tell_one_apple_from_two(duplicates_world):
    """A pair of landmarks of one apple fits one point to noise level; two touching apples do not."""
    X, fp, tri, apple_of = duplicates_world
    p, _ = build_problem(fp, camera_table(), tri["landmarks_init"], tri["observations_init"], inliers_only=False)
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
    assoc = find_duplicates(p, s, RefineConfig().association)
    merged = {(e["kept"], *e["merged"]) for e in assoc.merges}
    assert all(apple_of[min(g)] == apple_of[max(g)] for g in merged)
