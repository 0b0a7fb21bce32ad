"""Refine's mutual-best pairing (stages.refine.pairing): a broken track's fragments and one apple's two row
sides become one landmark; touching apples never do."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stages.refine import RefineConfig, refine
from stages.refine.config import CrossSideConfig, DuplicatesConfig, FragmentsConfig
from stages.refine.covariance import landmark_covariances
from stages.refine.graph import paper_graph
from stages.refine.pairing import find_cross_side, find_fragments, mutual_best, second_best, seen_together
from stages.refine.problem import build_problem
from stages.refine.solvers import SOLVERS
from stages.refine.state import extract
from stages.triangulate import TriangulateConfig, triangulate
from tests.worlds.crossside import cross_side_world
from tests.worlds.duplicates import DOUBLE, SPLIT
from tests.worlds.triangulate import camera_table

# the demo's landmark prior (data/runs/demo.yaml): at the paper's 5 cm a landmark is held at its DLT point
# through the drifting fused poses and cannot be judged by its residuals
CFG = RefineConfig(landmark_prior_sigma_m=1.0)


def _solved(frame_poses, tri):
    """The problem, the solved state and the landmarks' marginal covariances."""
    p, _ = build_problem(frame_poses, camera_table(), tri["landmarks_init"], tri["observations_init"],
                         inliers_only=CFG.observations == "inliers")
    graph = paper_graph(p, CFG)
    result = SOLVERS.lookup(CFG.solver)(graph, CFG)
    return p, extract(result.values, p.n_frames, p.n_landmarks), landmark_covariances(graph, result.values)


def _apples(p, groups, apple_of):
    return [tuple(apple_of[int(p.landmark_id[j])] for j in g) for g in groups]


@pytest.fixture(scope="module")
def duplicates_solved(duplicates_world):
    _, fp, tri, apple_of = duplicates_world
    return (*_solved(fp, tri), apple_of)


@pytest.fixture(scope="module")
def cross_world():
    w = cross_side_world()
    # triangulation's radius de-duplication off: this is about refine's pairing
    tri = triangulate(w.tracks, w.frame_poses, camera_table(), config=TriangulateConfig(dedup=False))
    return w, tri, _solved(w.frame_poses, tri)


def test_mutual_best_takes_one_partner_each_and_no_chain():
    # 0-1 is each one's best; 1-2 is 2's best but not 1's; 3-4 mutual; 2 stays alone
    pairs = np.array([[0, 1], [1, 2], [3, 4], [2, 3]])
    score = np.array([1.0, 2.0, 0.5, 3.0])
    assert mutual_best(pairs, score, 5).tolist() == [0, 2]
    # the next best of either member: 1's next is 2.0 (pair 1-2), 3's next is 3.0 (pair 2-3)
    assert second_best(pairs, score, 5)[[0, 2]].tolist() == [2.0, 3.0]


def test_broken_tracks_pair_and_touching_neighbours_do_not(duplicates_solved):
    p, s, cov, apple_of = duplicates_solved
    d = find_fragments(p, s, cov, FragmentsConfig())
    apples = _apples(p, d.groups, apple_of)
    # every pair is one apple: no touching neighbour (8 cm away, some of them beside a broken track) joined
    assert all(a == b for a, b in apples)
    # and every broken track found its other half: the world's fragments are disjoint in time, seen
    # through the solved poses within their covariances, and their union explains both
    ids = {tuple(sorted(int(p.landmark_id[j]) for j in g)) for g in d.groups}
    assert {(k, 1000 + k) for k in SPLIT} <= ids


def test_a_split_detection_is_not_a_fragment(duplicates_solved):
    # a detection split in two boxes gives two tracks seen in the same frames: one apple gives one box per
    # frame, so pairing (unlike the reprojection association) leaves them to it
    p, s, cov, _ = duplicates_solved
    rows = {int(i): j for j, i in enumerate(p.landmark_id)}
    a = np.array([rows[k] for k in DOUBLE])
    b = np.array([rows[2000 + k] for k in DOUBLE])
    assert seen_together(p, a, b).all()
    d = find_fragments(p, s, cov, FragmentsConfig())
    assert not any(2000 + k in p.landmark_id[g] for g in d.groups for k in DOUBLE)


def test_both_sides_of_an_apple_pair_and_touching_apples_stay_apart(cross_world):
    w, _, (p, s, cov) = cross_world
    # the passes disagree: each apple's two landmarks are the misalignment apart, close to the 8 cm between
    # touching apples, so one radius cannot tell them apart
    ids = p.landmark_id
    by_apple = {}
    for j, i in enumerate(ids.tolist()):
        by_apple.setdefault(w.apple_of[i], []).append(j)
    gaps = [np.linalg.norm(s.X[a] - s.X[b]) for a, b in by_apple.values()]
    assert np.median(gaps) > 0.5 * 0.08
    d = find_cross_side(p, s, cov, CrossSideConfig(enabled=True))
    apples = _apples(p, d.groups, w.apple_of)
    assert all(a == b for a, b in apples)
    # each pair holds one landmark of each pass (track ids below / above 1000)
    assert all(sorted(int(ids[j]) >= 1000 for j in g) == [False, True] for g in d.groups)
    # isolated apples and those in touching clusters alike find their other side: after the local
    # misalignment is removed, the two sides agree to the landmarks' millimetre covariances
    assert sorted(a for a, _ in apples) == list(range(len(w.X)))


def test_an_ambiguous_cluster_is_left_alone(cross_world):
    w, _, (p, s, cov) = cross_world
    # pass 2's landmarks scattered by half a fruit diameter per axis, which no local median removes, and
    # their covariances saying so: a cluster apple's own other side then fits about as well as its touching
    # neighbours' (8 cm away), so the ambiguity test refuses it, while an isolated apple has no rival
    sd = 0.04
    rng = np.random.default_rng(0)
    pass2 = p.landmark_id >= 1000
    X = s.X + np.where(pass2[:, None], rng.normal(0.0, sd, s.X.shape), 0.0)
    noisy = replace(s, X=X)
    d = find_cross_side(p, noisy, cov + np.where(pass2, sd ** 2, 0.0)[:, None, None] * np.eye(3),
                        CrossSideConfig(enabled=True, ambiguity_ratio=4.0))
    apples = _apples(p, d.groups, w.apple_of)
    assert all(a == b for a, b in apples)
    paired = np.zeros(len(w.X), bool)
    paired[[a for a, _ in apples]] = True
    assert paired[~w.clustered].mean() > paired[w.clustered].mean()


def test_refine_merges_the_pairs_and_relabels_observations(cross_world):
    w, tri, _ = cross_world
    cfg = RefineConfig(landmark_prior_sigma_m=1.0,
                       association=DuplicatesConfig(cross_side=CrossSideConfig(enabled=True, mode="merge")))
    out = refine(w.frame_poses, camera_table(), tri["landmarks_init"], tri["observations_init"], None, config=cfg)
    lm = out["landmarks_refined"]
    # one landmark per apple, each apple's own
    assert lm.num_rows == len(w.X)
    assert sorted(w.apple_of[int(t)] for t in lm.column("track_id").to_numpy()) == list(range(len(w.X)))
    new = out["observations_refined"].column("track_id").to_numpy()
    old = tri["observations_init"].column("track_id").to_numpy()
    assert all(w.apple_of[int(o)] == w.apple_of[int(n)] for o, n in zip(old, new))


def _two_side_gap_m(w, out) -> float:
    """Median distance between each apple's two landmarks (one per pass) after refinement [m]."""
    lm = out["landmarks_refined"]
    xyz = np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    by_apple: dict[int, list[int]] = {}
    for j, t in enumerate(lm.column("track_id").to_numpy().tolist()):
        by_apple.setdefault(w.apple_of[t], []).append(j)
    return float(np.median([np.linalg.norm(xyz[a] - xyz[b]) for a, b in by_apple.values()]))


def test_cross_side_closures_align_the_passes_and_keep_both_landmarks(cross_world):
    w, tri, _ = cross_world
    closed, open_ = (RefineConfig(landmark_prior_sigma_m=1.0, association=DuplicatesConfig(
        rounds=0, fragments=FragmentsConfig(enabled=False), cross_side=CrossSideConfig(enabled=on)))
        for on in (True, False))
    run = lambda cfg: refine(w.frame_poses, camera_table(), tri["landmarks_init"], tri["observations_init"], None,
                             config=cfg)
    with_closures, without = run(closed), run(open_)
    # no landmark is merged: a closure only ties the two passes' landmarks of an apple together
    assert with_closures["landmarks_refined"].num_rows == without["landmarks_refined"].num_rows == 2 * len(w.X)
    assert with_closures["refine_report"]["problem"]["factors"]["landmark_closure"] == len(w.X)
    # without closures the passes stay apart by about the misalignment (5.8 cm): the GNSS priors carry it;
    # with them the two landmarks of an apple agree to their millimetre covariances, far under half of it
    gap_open, gap_closed = _two_side_gap_m(w, without), _two_side_gap_m(w, with_closures)
    assert gap_open > 0.5 * np.linalg.norm([0.05, 0.0, 0.03])
    assert gap_closed < 0.5 * gap_open
