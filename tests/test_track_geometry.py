"""Boxes, gated assignment and the pose-based motion prior against worked examples and known geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.types import Intrinsics
from stages.common.boxes import iou_matrix
from stages.track.assign import assign
from stages.track.boxes import from_centre
from stages.track.config import MotionPriorConfig
from stages.common.poses import Poses
from stages.common.projection import pixel_rays, world_rays
from stages.track.rays import RayTriangulator
from stages.track.prior import MotionPrior

K = Intrinsics(500.0, 500.0, 319.5, 239.5, 640, 480)
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_iou_of_a_shifted_box_is_w_minus_d_over_w_plus_d():
    w, d = 30.0, 12.0
    a = from_centre(np.array([[100.0, 100.0]]), np.array([[w, w]]))
    b = from_centre(np.array([[100.0 + d, 100.0]]), np.array([[w, w]]))
    assert iou_matrix(a, b)[0, 0] == pytest.approx((w - d) / (w + d))


def test_assign_takes_the_gated_optimum_and_reports_leftovers():
    cost = np.array([[1.0, 5.0, np.inf], [2.0, 1.5, 9.0]])
    pairs, un_r, un_c = assign(cost, max_cost=3.0)
    assert pairs.tolist() == [[0, 0], [1, 1]] and un_r.tolist() == [] and un_c.tolist() == [2]
    # the ungated optimum (0,1)+(1,0) = 7 is worse than (0,0)+(1,1) = 2.5, and the gate removes the 5
    pairs, un_r, un_c = assign(np.array([[1.0, 0.5], [0.6, 9.0]]), max_cost=2.0)
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (1, 0)]
    pairs, un_r, un_c = assign(np.array([[4.0]]), max_cost=3.0)
    assert len(pairs) == 0 and un_r.tolist() == [0] and un_c.tolist() == [0]
    pairs, un_r, un_c = assign(np.zeros((0, 2)), 1.0)
    assert len(pairs) == 0 and un_c.tolist() == [0, 1]


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-3, 3), st.floats(-2, 2), st.floats(0.3, 8.0),
       st.floats(5, 635), st.floats(5, 475))
def test_backproject_then_project_returns_the_pixel(yaw, cx, cy, depth, u, v):
    pose = Poses.from_arrays([rot_z(yaw) @ R_NORTH], [np.array([cx, cy, 1.5])])
    X = pose.to_world(pixel_rays(K, np.array([[u, v]])) * depth, 0)
    uv, z = pose.project(K, X, 0)
    np.testing.assert_allclose(uv, [[u, v]], atol=1e-8)
    assert z[0] == pytest.approx(depth)


def test_prior_step_with_the_true_depth_predicts_the_true_pixel():
    X = np.array([[0.3, 1.4, 1.7], [-0.2, 1.9, 1.2], [0.8, 1.6, 1.5]])
    a = Poses.from_arrays([rot_z(0.01) @ R_NORTH], [np.array([0.0, 0.0, 1.5])])
    b = Poses.from_arrays([rot_z(-0.02) @ R_NORTH], [np.array([0.05, 0.01, 1.49])])
    uv_a, z_a = a.project(K, X, 0)
    uv_b, z_b = b.project(K, X, 0)
    prior = MotionPrior(MotionPriorConfig(), K)
    prior.extend(3)
    prior.depth[:] = z_a
    pred, informed, depth_b = prior.step(uv_a[:, None, :], a, b, dt=1)
    np.testing.assert_allclose(pred[:, 0], uv_b, atol=1e-9)
    np.testing.assert_allclose(depth_b, z_b, atol=1e-12)
    assert informed.all()


def test_prior_error_under_sideways_motion_is_the_parallax_of_the_depth_error():
    # camera translates b metres along its own x: a point at depth z moves by fx * b / z pixels, so a
    # prediction made with depth z0 misses by fx * b * |1/z - 1/z0|
    b, z, z0 = 0.046, 1.4, MotionPriorConfig().initial_depth_m
    a_pose = Poses.from_arrays([R_NORTH], [np.zeros(3)])
    b_pose = Poses.from_arrays([R_NORTH], [np.array([b, 0.0, 0.0])])
    X = a_pose.to_world(pixel_rays(K, np.array([[300.0, 200.0]])) * z, 0)
    prior = MotionPrior(MotionPriorConfig(), K)
    prior.extend(1)
    pred, _, _ = prior.step(np.array([[[300.0, 200.0]]]), a_pose, b_pose, dt=1)
    truth, _ = b_pose.project(K, X, 0)
    assert np.linalg.norm(pred[0, 0] - truth[0]) == pytest.approx(K.fx * b * abs(1 / z - 1 / z0), rel=1e-9)


def test_prior_modes_velocity_and_none():
    pts = np.array([[[100.0, 50.0]], [[10.0, 20.0]]])
    vel = MotionPrior(MotionPriorConfig(mode="velocity"), K)
    vel.extend(2)
    # two detections of track 0, three frames apart: velocity (9, -3) / 3 px per frame; the anchor follows
    vel.detected(np.array([0]), np.array([[91.0, 53.0]]), 2, None)
    vel.detected(np.array([0]), np.array([[100.0, 50.0]]), 5, None)
    np.testing.assert_allclose(vel.vel[0], [3.0, -1.0])
    np.testing.assert_allclose(vel.anchor[0], [100.0, 50.0])
    pred, informed, _ = vel.step(pts, None, None, dt=2)
    np.testing.assert_allclose(pred[:, 0], [[106.0, 48.0], [10.0, 20.0]])
    assert informed.tolist() == [True, False]
    none = MotionPrior(MotionPriorConfig(mode="none"), K)
    none.extend(2)
    none.detected(np.array([0, 1]), pts[:, 0], 0, Poses.from_arrays([R_NORTH], [np.zeros(3)]))
    pred, informed, _ = none.step(pts, Poses.from_arrays([R_NORTH], [np.zeros(3)]), Poses.from_arrays([R_NORTH], [np.ones(3)]), 1)
    np.testing.assert_allclose(pred, pts)
    assert not informed.any()
    # poses mode without a pose falls back to the velocity
    poses = MotionPrior(MotionPriorConfig(), K)
    poses.extend(2)
    poses.vel[1] = [-2.0, 0.0]
    pred, informed, _ = poses.step(pts, None, Poses.from_arrays([R_NORTH], [np.zeros(3)]), dt=1)
    np.testing.assert_allclose(pred[:, 0], [[100.0, 50.0], [8.0, 20.0]])
    assert informed.tolist() == [False, True]


def test_triangulation_recovers_the_point_once_the_parallax_is_reached():
    X = np.array([0.4, 1.6, 1.3])
    tri = RayTriangulator()
    tri.extend(1)
    theta = MotionPriorConfig().min_parallax_deg
    # camera steps of 1 cm sideways at 1.6 m: the ray angle grows by about 0.36 deg per step
    steps = [Poses.from_arrays([R_NORTH], [np.array([0.01 * k, 0.0, 1.5])]) for k in range(8)]
    angles = []
    for pose in steps:
        uv, _ = pose.project(K, X[None], 0)
        tri.observe(np.array([0]), pose.centre[0], world_rays(K, uv, pose.R_wc[0]))
        d0 = X - steps[0].centre[0]
        dk = X - pose.centre[0]
        angles.append(np.degrees(np.arccos(np.clip(d0 @ dk / np.linalg.norm(d0) / np.linalg.norm(dk), -1, 1))))
        P, ok = tri.points(theta)
        assert ok[0] == (angles[-1] >= theta - 1e-9)
        if ok[0]:
            np.testing.assert_allclose(P[0], X, atol=1e-9)
    assert any(a < theta for a in angles) and any(a >= theta for a in angles)


def test_detections_triangulate_the_depth_and_the_step_then_predicts_the_true_pixel():
    X = np.array([[0.1, 1.3, 1.4]])
    cfg = MotionPriorConfig()
    prior = MotionPrior(cfg, K)
    prior.extend(1)
    poses = [Poses.from_arrays([R_NORTH], [np.array([0.05 * k, 0.0, 1.5])]) for k in range(3)]
    for k, pose in enumerate(poses):
        uv, z = pose.project(K, X, 0)
        prior.detected(np.array([0]), uv, k, pose)
    # after 10 cm of baseline at 1.3 m the rays span ~4.4 deg > 1.2 deg: the depth is the true one
    assert prior.depth[0] == pytest.approx(z[0], abs=1e-9)
    later = Poses.from_arrays([rot_z(0.05) @ R_NORTH], [np.array([0.2, 0.1, 1.5])])
    pred, informed, depth_b = prior.step(prior.anchor[:, None, :], poses[-1], later, dt=1)
    np.testing.assert_allclose(pred[0, 0], later.project(K, X, 0)[0][0], atol=1e-6)
    assert depth_b[0] == pytest.approx(later.project(K, X, 0)[1][0])
    # one detection: no parallax yet, the depth stays the camera-to-row distance
    fresh = MotionPrior(cfg, K)
    fresh.extend(1)
    uv, _ = poses[0].project(K, X, 0)
    fresh.detected(np.array([0]), uv, 0, poses[0])
    assert fresh.depth[0] == cfg.initial_depth_m


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 40), st.integers(0, 2 ** 31 - 1))
def test_median_of_good_points_is_the_nan_median(n, seed):
    from stages.track.points import _median_of_good

    rng = np.random.default_rng(seed)
    disp = rng.normal(0, 5, (n, 5, 2))
    good = rng.uniform(size=(n, 5)) > 0.5
    good[np.arange(n), rng.integers(0, 5, n)] = True  # a visible track has at least one good point
    expected = np.nanmedian(np.where(good[..., None], disp, np.nan), axis=1)
    np.testing.assert_allclose(_median_of_good(disp, good), expected, atol=1e-12)
