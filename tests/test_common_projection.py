"""The shared pinhole projection and DLT against a small synthetic world with known poses and points."""

from __future__ import annotations

import numpy as np
import pytest

from stages.common.projection import pixel_rays, project, reprojection_px, to_camera, to_world, world_rays
from stages.common.segments import segment_max, segment_mean, segment_median
from stages.common.triangulation import dlt, normalise
from tests.worlds.projection import EPS, R_NORTH, K, world


def test_a_point_on_the_optical_axis_projects_to_the_principal_point():
    Xc = to_camera(np.array([[0.0, 3.0, 1.5]]), R_NORTH, np.array([0.0, 0.0, 1.5]))
    np.testing.assert_array_equal(Xc, [[0.0, 0.0, 3.0]])
    uv, z = project(K, Xc)
    np.testing.assert_array_equal(uv, [[K.cx, K.cy]])
    assert z[0] == 3.0


def test_project_then_back_along_the_pixel_ray_returns_the_point():
    R, c, X = world()
    Xc = to_camera(X[:, None, :], R[None], c[None])  # (points, cameras, 3)
    uv, z = project(K, Xc)
    back = to_world(pixel_rays(K, uv.reshape(-1, 2)).reshape(uv.shape[:-1] + (3,)) * z[..., None], R[None], c[None])
    # a few roundings of metre-sized values per step: tens of eps times the largest coordinate
    np.testing.assert_allclose(back, np.broadcast_to(X[:, None], back.shape), rtol=0, atol=64 * EPS * 4.0)
    # one rotation for all points (one matrix product) agrees with the stacked form
    np.testing.assert_allclose(to_camera(X, R[0], c[0]), Xc[:, 0], rtol=0, atol=16 * EPS * 4.0)


def test_reprojection_of_the_true_pixel_is_zero_and_grows_with_the_pixel_offset():
    R, c, X = world()
    Xc = to_camera(X[:, None, :], R[None], c[None])
    uv, _ = project(K, Xc)
    assert np.array_equal(reprojection_px(K, Xc, uv), np.zeros(uv.shape[:-1]))
    err = reprojection_px(K, Xc, uv + np.array([3.0, 4.0]))
    # pixels of a few hundred px carry rounding of ~1e-13 px
    np.testing.assert_allclose(err, 5.0, rtol=0, atol=1e3 * EPS * 1e3)


def test_world_rays_point_at_the_points():
    R, c, X = world()
    uv, _ = project(K, to_camera(X, R[1], c[1]))
    d = world_rays(K, uv, R[1])
    truth = (X - c[1]) / np.linalg.norm(X - c[1], axis=1, keepdims=True)
    np.testing.assert_allclose(d, truth, rtol=0, atol=64 * EPS)


def test_behind_the_camera_there_is_no_pixel_and_the_error_is_infinite():
    c = np.zeros(3)
    X = np.array([[0.1, -2.0, 0.2], [0.1, 0.0, 0.2], [0.1, 2.0, 0.2], [np.nan, 1.0, 0.0]])  # behind, at, in front
    Xc = to_camera(X, R_NORTH, c)
    uv, z = project(K, Xc)
    assert np.isnan(uv[[0, 1, 3]]).all() and np.isfinite(uv[2]).all()
    np.testing.assert_array_equal(z[:3], [-2.0, 0.0, 2.0])
    # the mirror image of the point behind lands on a real pixel: it still gets no error but inf
    mirror, _ = project(K, -Xc[:1])
    err = reprojection_px(K, Xc, np.vstack([mirror, mirror, uv[2:3], mirror]))
    assert np.isinf(err[[0, 1, 3]]).all() and err[2] == 0.0


def test_dlt_recovers_a_point_from_noiseless_views():
    R, c, X = world()
    origin = c.mean(0)
    Xc = to_camera(X[:, None, :], R[None], c[None])
    uv, _ = project(K, Xc)
    xn = normalise(uv, K.fx, K.fy, K.cx, K.cy)
    B, V = X.shape[0], R.shape[0]
    R_cw = np.broadcast_to(np.swapaxes(R, 1, 2)[None], (B, V, 3, 3))
    mask = np.ones((B, V), bool)
    P, ok = dlt(xn, R_cw, np.broadcast_to((c - origin)[None], (B, V, 3)), mask)
    assert ok.all()
    # the SVD's null vector is exact to ~eps times the condition of A (rows scaled to unit length,
    # baselines of ~1 m at ~3 m range: condition ~1e2) times the point's distance from the origin (~4 m)
    np.testing.assert_allclose(P + origin, X, rtol=0, atol=1e2 * 64 * EPS * 4.0)
    # one view fixes no point
    _, ok1 = dlt(xn, R_cw, np.broadcast_to((c - origin)[None], (B, V, 3)), mask & (np.arange(V) == 0))
    assert not ok1.any()


def test_normalise_is_the_pixel_ray():
    uv = np.array([[0.0, 0.0], [320.0, 240.0], [639.0, 479.0]])
    np.testing.assert_array_equal(normalise(uv, K.fx, K.fy, K.cx, K.cy), pixel_rays(K, uv)[:, :2])


@pytest.mark.parametrize("mask", [None, np.array([True, False, True, True, True, False])])
def test_segment_reductions(mask):
    v = np.array([1.0, 5.0, 3.0, 2.0, 8.0, 4.0])
    seg = np.array([0, 0, 0, 2, 2, 2])
    keep = np.ones(6, bool) if mask is None else mask
    med = segment_median(v, seg, 3, mask)
    mx = segment_max(v, seg, 3, mask)
    for s in (0, 2):
        sel = keep & (seg == s)
        assert med[s] == np.median(v[sel]) and mx[s] == v[sel].max()
    assert np.isnan(med[1]) and mx[1] == -np.inf
    mean = segment_mean(np.stack([v, 2 * v], 1), seg, 3)
    np.testing.assert_array_equal(mean[0], [3.0, 6.0])
    assert np.isnan(mean[1]).all()
