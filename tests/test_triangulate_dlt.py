"""Linear triangulation, view selection and hypothesis sampling on worlds with exact observations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas import landmarks as ls
from stages.triangulate import TriangulateConfig, triangulate
from stages.common.triangulation import dlt, normalise
from stages.triangulate.sampling import view_pairs
from stages.triangulate.views import spread_views
from tests.worlds.triangulate import K, frame_poses_table, project, row_world


def _positions(lm) -> np.ndarray:
    return np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (4810.0, -2630.0, 95.0)])
def test_exact_observations_recover_every_landmark_below_a_millimetre(offset):
    # far from the ENU origin too: the per-track origin shift must keep the DLT conditioned
    w = row_world(n_frames=40, n_apples=40)
    C = w.C + np.asarray(offset)
    out = triangulate(w.tracks, frame_poses_table(w.R, C), w.camera, config=TriangulateConfig())
    lm = ls.LANDMARKS_INIT.validate(out["landmarks_init"])
    assert lm.column("status").to_pylist() == ["accepted"] * len(w.X)
    err = np.linalg.norm(_positions(lm) - (w.X[lm.column("track_id").to_numpy()] + np.asarray(offset)), axis=1)
    assert err.max() < 1e-3
    # float32 pixels (resolution ~6e-5 px at 1000 px) are the only error left: medians far below the gate
    assert np.nanmax(lm.column("median_reproj_px").to_numpy()) < 1e-2
    assert out["observations_init"].column("inlier").to_numpy().all()


def test_batched_dlt_equals_one_track_at_a_time():
    rng = np.random.default_rng(3)
    w = row_world(n_frames=12, n_apples=5)
    uv, _ = project(w.R, w.C, w.X)
    xn = normalise(uv.transpose(1, 0, 2), K.fx, K.fy, K.cx, K.cy)  # (tracks, views, 2)
    R_cw = np.broadcast_to(np.swapaxes(w.R, 1, 2), (5,) + w.R.shape)
    c = np.broadcast_to(w.C, (5,) + w.C.shape)
    mask = rng.random((5, 12)) < 0.7
    mask[:, :2] = True
    X, ok = dlt(xn, R_cw, c, mask)
    for t in range(5):
        Xt, okt = dlt(xn[t:t + 1], R_cw[t:t + 1], c[t:t + 1], mask[t:t + 1])
        assert okt[0] == ok[t]
        np.testing.assert_allclose(Xt[0], X[t], rtol=0, atol=1e-9)
    np.testing.assert_allclose(X, w.X, atol=1e-9)


def test_dlt_flags_one_ray_seen_from_one_place_as_degenerate():
    # a parked camera watching a still apple: every view gives the same ray, the null space is 2-D
    w = row_world(n_frames=6, n_apples=1)
    uv, _ = project(w.R, w.C, w.X)
    xn = normalise(np.repeat(uv[:1, 0], 6, 0)[None], K.fx, K.fy, K.cx, K.cy)
    X, ok = dlt(xn, np.swapaxes(w.R, 1, 2)[None], np.repeat(w.C[:1], 6, 0)[None], np.ones((1, 6), bool))
    assert not ok[0] and np.isnan(X).all()


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 200), max_views=st.integers(2, 40))
def test_spread_views_span_the_track_without_repeats(n, max_views):
    idx, valid = spread_views(np.array([7]), np.array([n]), max_views)
    sel = idx[0][valid[0]] - 7
    m = min(n, max_views)
    assert len(sel) == m and len(np.unique(sel)) == m
    assert sel[0] == 0 and (m == 1 or sel[-1] == n - 1)
    if m > 1:  # evenly spread: no gap wider than the nominal spacing rounded up
        assert np.diff(sel).max() <= int(np.ceil((n - 1) / (m - 1)))


def test_view_pairs_are_distinct_exhaustive_when_few_and_reproducible():
    n = np.array([2, 5, 13, 14, 24])
    a, b, valid = view_pairs(n, np.array([10, 11, 12, 13, 14]), 84, 24, seed=0)
    assert (a[valid] != b[valid]).all()
    assert (np.maximum(a, b)[valid] < np.repeat(n, valid.sum(1))).all()
    for row, k in enumerate(n):
        pairs = {tuple(sorted(p)) for p in zip(a[row][valid[row]], b[row][valid[row]])}
        if k * (k - 1) // 2 <= 84:  # every pair exactly once
            assert len(pairs) == valid[row].sum() == k * (k - 1) // 2
        else:
            assert valid[row].sum() == 84
    # a track draws the same pairs whatever else shares its batch
    a2, b2, v2 = view_pairs(n[-1:], np.array([14]), 84, 24, seed=0)
    assert np.array_equal(a2[0], a[-1]) and np.array_equal(b2[0], b[-1]) and np.array_equal(v2[0], valid[-1])
    a3, _, _ = view_pairs(n[-1:], np.array([14]), 84, 24, seed=1)
    assert not np.array_equal(a3[0], a[-1])


def test_view_selection_uses_the_whole_track_not_its_first_views():
    # 60 views of one apple: with max_views 6 the selection must reach the last frame
    w = row_world(n_frames=60, n_apples=1, step_m=0.02)
    out = triangulate(w.tracks, w.frame_poses, w.camera, config=TriangulateConfig(max_views=6))
    lm = out["landmarks_init"]
    fids = w.tracks.column("frame_id").to_numpy()
    C = w.C[[fids.min(), fids.max()]]
    rays = w.X[0] - C
    full = np.degrees(np.arccos(rays[0] @ rays[1] / np.linalg.norm(rays, axis=1).prod()))
    assert lm.column("max_parallax_deg").to_numpy()[0] == pytest.approx(full, rel=1e-4)

