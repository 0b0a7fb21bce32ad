"""``bench.landmark_budget``'s triangulation, and the identity evaluation's cross-side pairing that it uses, on small
worlds with known answers."""

from __future__ import annotations

import numpy as np

from bench.landmark_budget import ray_points, world_rays
from schemas.types import Intrinsics
from stages.yieldmap.identity import Labelled, cross_side_distances

K = Intrinsics(fx=256.0, fy=256.0, cx=256.0, cy=160.0, width=512, height=320)


def _world(n_views: int = 12):
    """Three apples about 2 m beside a camera that drives along +x looking sideways (optical z along +y, as the
    twin's camera looks at its row): the cameras' centres, the apples' exact pixels, the rotations and each
    view's apple."""
    apples = np.array([[0.3, 2.0, 1.1], [0.9, 2.2, 1.6], [1.4, 1.9, 0.8]])
    # camera axes in the world: x right = +x, y down = -z, z forward = +y
    R_wc = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    centres = np.column_stack([np.linspace(-0.5, 2.0, n_views), np.zeros(n_views), np.full(n_views, 1.2)])
    seg, origin, uv = [], [], []
    for j, X in enumerate(apples):
        for c in centres:
            Xc = R_wc.T @ (X - c)
            uv.append([K.fx * Xc[0] / Xc[2] + K.cx, K.fy * Xc[1] / Xc[2] + K.cy])
            origin.append(c)
            seg.append(j)
    R = np.repeat(R_wc[None], len(seg), 0)
    return apples, np.array(origin), np.array(uv), R, np.array(seg)


def test_exact_pixels_give_the_apples_back():
    apples, origin, uv, R, seg = _world()
    X = ray_points(origin, world_rays(K, uv, R), seg, len(apples))
    # exact projections: only float64 round-off remains (metres, a few operations per ray)
    assert np.abs(X - apples).max() < 1e-9


def test_a_shift_of_every_camera_shifts_every_landmark_by_it():
    apples, origin, uv, R, seg = _world()
    shift = np.array([0.02, -0.01, 0.005])
    X = ray_points(origin + shift, world_rays(K, uv, R), seg, len(apples))
    assert np.abs(X - (apples + shift)).max() < 1e-9


def test_parallel_rays_and_empty_segments_are_nan():
    origin = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    d = np.array([[0.0, 1, 0], [0.0, 1, 0]])
    X = ray_points(origin, d, np.array([0, 0]), 2)
    assert np.isnan(X).all()


def test_cross_side_pairs_each_sides_best_landmark_of_an_apple():
    # apple 0: two landmarks on side +1 (the one with more votes counts), one on side -1; apple 1 one side only;
    # apple 2 both sides but one point is NaN (not triangulated): no pair; row -1 is a spurious landmark
    apple = np.array([0, 0, 0, 1, 2, 2, -1])
    side = np.array([1, 1, -1, 1, 1, -1, 1])
    votes = np.array([5, 9, 4, 3, 6, 6, 2])
    xyz = np.array([[9.0, 9, 9], [0.0, 0, 0], [0.03, 0.04, 0], [1, 1, 1], [2, 2, 2], [np.nan, 0, 0], [5, 5, 5]])
    lab = Labelled(apple=apple, share=np.ones(len(apple)), votes=votes, side=side)
    d = cross_side_distances(lab, xyz)
    np.testing.assert_allclose(d, [0.05])
