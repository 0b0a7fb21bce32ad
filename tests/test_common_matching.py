"""Greedy one-to-one matching (stages.common.matching) against a brute-force reference and worked examples."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stages.common.matching import greedy_match


def brute_force(a: np.ndarray, b: np.ndarray, radius: float) -> tuple[list[int], list[int]]:
    """The O(N M) greedy reference: every pair within ``radius``, by distance, kept while both points are free."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    cand = sorted((d[i, j], i, j) for i in range(len(a)) for j in range(len(b)) if d[i, j] <= radius)
    used_a, used_b, ia, jb = set(), set(), [], []
    for _, i, j in cand:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            ia.append(i)
            jb.append(j)
    return ia, jb


@pytest.mark.parametrize("seed", range(20))
def test_matches_the_brute_force_greedy_on_random_clouds(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(0, 60, 2)
    # points in a 2 m cube with a 0.4 m radius: many points share candidates, so the order matters
    a, b = rng.uniform(0, 2, (n, 3)), rng.uniform(0, 2, (m, 3))
    ia, jb = greedy_match(a, b, 0.4)
    ref_a, ref_b = brute_force(a, b, 0.4)
    # continuous random coordinates have no distance ties, so the greedy order is unique
    assert ia.tolist() == ref_a and jb.tolist() == ref_b
    assert ia.dtype == jb.dtype == np.int64


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 30), st.integers(0, 30), st.floats(0.05, 1.5))
def test_matches_the_brute_force_greedy_for_any_radius(seed, n, m, radius):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0, 1, (n, 2)), rng.uniform(0, 1, (m, 2))
    ia, jb = greedy_match(a, b, radius)
    assert (ia.tolist(), jb.tolist()) == brute_force(a, b, radius)


def test_a_point_with_more_than_eight_candidates_still_finds_the_free_one():
    # truth 0..8 on a line at 0.01..0.09 m from landmark 0; landmarks 1..8 sit on truths 0..7, so
    # landmark 0's eight nearest truths are all taken and only its ninth (0.09 m) is free
    truth = np.array([[0.01 * (k + 1), 0.0, 0.0] for k in range(9)])
    points = np.vstack([[[0.0, 0.0, 0.0]], truth[:8]])
    ia, jb = greedy_match(points, truth, 0.25)
    assert sorted(zip(ia.tolist(), jb.tolist())) == [(0, 8)] + [(k + 1, k) for k in range(8)]
    # the eight zero-distance pairs come first, then the 0.09 m one
    assert ia.tolist()[-1] == 0


def test_closest_pair_wins_and_far_pairs_do_not_match():
    a = np.array([[0.0, 0.0], [0.3, 0.0], [5.0, 5.0]])
    b = np.array([[0.2, 0.0]])
    # b0 is 0.1 m from a1 and 0.2 m from a0: a1 takes it, a0 stays unmatched; a2 is out of range
    ia, jb = greedy_match(a, b, 0.25)
    assert ia.tolist() == [1] and jb.tolist() == [0]
    assert greedy_match(a, b, 0.05)[0].size == 0
    assert greedy_match(np.zeros((0, 2)), b, 1.0)[0].shape == (0,)
    assert greedy_match(a, np.zeros((0, 2)), 1.0)[1].shape == (0,)
