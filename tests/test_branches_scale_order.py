"""The scale order of the tokens (paper 000 Eq. 5): a rank of α r + β (1 - l) + γ z - δ q with a Morton-index
tie-break, a function of the token set alone, with an exact inverse."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stages.branches.config import BranchesConfig, ScaleOrderConfig
from stages.branches.morton import morton_order
from stages.branches.scale_order import restore, scale_order, scale_score
from stages.branches.tokens import Tokens, tokens
from tests.worlds import branches as wb

CFG = ScaleOrderConfig()


def _tokens(radius, linearity, range_m, confidence) -> Tokens:
    T = len(radius)
    z = np.zeros(T)
    return Tokens(np.zeros((T, 3)), z, z.astype(np.int64), np.asarray(range_m, float), np.zeros(0, np.int64),
                  np.asarray(linearity, float), z, z, z, np.asarray(confidence, float), np.zeros((T, 3)),
                  z.astype(np.int64), np.asarray(radius, float))


# coarse grids of feature values, so that equal scores (ties) are frequent
features = st.integers(1, 40).flatmap(lambda n: st.tuples(*(st.lists(st.sampled_from(v), min_size=n, max_size=n)
                                                            for v in ((0.0, 0.01, 0.05), (0.2, 0.5, 0.9),
                                                                      (0.5, 1.0, 3.5), (0.25, 1.0)))))


@settings(max_examples=60, deadline=None)
@given(f=features)
def test_the_order_sorts_the_score_and_breaks_ties_by_morton_index(f):
    tok = _tokens(*f)
    order = scale_order(tok, CFG)
    assert sorted(order.tolist()) == list(range(len(order)))
    s = scale_score(*(np.asarray(a) for a in f), CFG)[order]
    assert np.all(np.diff(s) >= 0)
    tie = np.diff(s) == 0
    assert np.all(np.diff(order)[tie] > 0)
    seq = np.arange(len(order)) * 3.0
    np.testing.assert_array_equal(seq[order][restore(order)], seq)


@settings(max_examples=60, deadline=None)
@given(f=features, who=st.integers(0, 39), grow=st.floats(0.001, 0.1))
def test_a_thicker_or_farther_token_never_moves_earlier_and_a_surer_one_never_later(f, who, grow):
    f = [np.asarray(a, float) for a in f]
    i = who % len(f[0])
    rank = lambda g: int(restore(scale_order(_tokens(*g), CFG))[i])
    base = rank(f)
    for k, sign in ((0, +1), (2, +1), (1, -1), (3, -1)):  # radius, range up -> later; linearity, confidence up -> earlier
        g = [a.copy() for a in f]
        g[k][i] += grow
        assert (rank(g) - base) * sign >= 0, k


def test_the_scale_order_of_a_permuted_map_is_the_same_token_sequence():
    xyz = wb.world(per_m2=20_000)
    rng_m = np.linalg.norm(xyz[:, 1:], axis=1)
    cfg = BranchesConfig()

    def sequence(perm):
        tok = tokens(xyz[perm], rng_m[perm], cfg.tokens)
        tok = tok.take(morton_order(tok.xyz, tok.range_m, cfg.morton_bits))
        return tok.xyz[scale_order(tok, CFG)]

    a = sequence(np.arange(len(xyz)))
    b = sequence(np.random.default_rng(3).permutation(len(xyz)))
    assert a.tobytes() == b.tobytes()


def test_the_provisional_radius_orders_the_cylinders_by_their_true_radius():
    # sqrt(λ2 + λ3) of a neighbourhood on a cylinder's surface grows with its radius (r²/2 per orthogonal axis
    # for the full circle; less for a cell-mean cloud, but monotone in r): 30 > 20 > 12 mm
    cfg = BranchesConfig().tokens
    med = []
    for cyl in wb.THREE:
        xyz = wb.world((cyl,), per_m2=40_000)
        med.append(float(np.median(tokens(xyz, np.linalg.norm(xyz[:, 1:], axis=1), cfg).radius_m)))
    assert med[0] > med[1] > med[2] > 0
    # and never more than the radius itself plus the noise: the cell means lie on or inside the surface
    assert all(m <= c.radius + 0.002 * 3 for m, c in zip(med, wb.THREE))
