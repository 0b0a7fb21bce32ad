"""Revisit relative pose (paper 002): Eq. 22, masked SIFT + E + recoverPose + metric scale, ICP and FPFH, on small
worlds with known motion (tests/worlds/revisit.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.errors import ConfigError, InputDataError
from stages.revisit.camera_pose import essential_pose, relative_pose_sift
from stages.revisit.config import RevisitConfig
from stages.revisit.features import sift_matches
from stages.revisit.lidar_pose import relative_pose_fpfh, relative_pose_icp
from stages.revisit.masks import box_mask
from stages.revisit.ransac import ransac_iterations
from stages.revisit.scale import keypoint_depths, metric_scale
from tests.worlds import revisit as world


def _rot_err_deg(R: np.ndarray, R_true: np.ndarray) -> float:
    return math.degrees(math.acos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1)))


def test_ransac_iterations_follow_eq_22():
    # M = log(1 - q) / log(1 - (1 - e)^s), rounded up
    assert ransac_iterations(0.99, 0.5, 5) == math.ceil(math.log(0.01) / math.log(1 - 0.5 ** 5))  # 146
    assert ransac_iterations(0.999, 0.5, 5) == math.ceil(math.log(0.001) / math.log(1 - 1 / 32))
    assert ransac_iterations(0.99, 0.0, 5) == 1  # no outliers: any sample is clean
    assert ransac_iterations(0.99, 0.3, 8) > ransac_iterations(0.99, 0.3, 5)  # bigger samples are dirtier
    with pytest.raises(ConfigError, match="outlier_ratio 1.0"):
        ransac_iterations(0.99, 1.0, 5)


def test_essential_matrix_runs_the_eq_22_iteration_count(monkeypatch):
    import cv2

    seen = {}
    real = cv2.findEssentialMat

    def spy(*args):
        seen["max_iters"] = args[6]
        return real(*args)

    monkeypatch.setattr(cv2, "findEssentialMat", spy)
    X_a = world.points(60)
    R, t = world.relative_motion()
    cfg = RevisitConfig(confidence=0.995, outlier_ratio=0.4)
    essential_pose(world.K, world.project(X_a), world.project(X_a @ R.T + t), cfg)
    assert seen["max_iters"] == math.ceil(math.log(0.005) / math.log(1 - 0.6 ** 5))


def test_matched_points_give_rotation_and_metric_translation():
    """The E / recoverPose / scale steps on exact projections with pixel noise and 20 % gross outliers."""
    rng = np.random.default_rng(1)
    X_a = world.points(200)
    R, t = world.relative_motion(yaw_deg=4.0, baseline_m=0.4)
    uv_a = world.project(X_a) + rng.normal(0, 0.3, (200, 2))
    uv_b = world.project(X_a @ R.T + t) + rng.normal(0, 0.3, (200, 2))
    bad = rng.random(200) < 0.2
    uv_b[bad] = rng.uniform([0, 0], [world.K.width, world.K.height], (bad.sum(), 2))
    R_est, t_unit, inl = essential_pose(world.K, uv_a, uv_b, RevisitConfig())
    # one match constrains the rotation to about sigma / f = 0.3 / 400 rad; 160 clean matches average that
    # down, so 3 single-match sigmas (0.13 deg) is a loose bound
    assert _rot_err_deg(R_est, R) < math.degrees(3 * 0.3 / world.K.fx)
    assert inl.sum() >= 0.7 * 200 and not (inl & bad).sum() > 0.02 * 200  # the 1 px threshold keeps few outliers
    depth = keypoint_depths(world.K, X_a, np.ones((world.K.height, world.K.width), bool), uv_a[inl], 2.0)
    s, n, spread = metric_scale(world.K, R_est, t_unit, uv_a[inl], uv_b[inl], depth)
    assert n >= 100 and spread < RevisitConfig().max_scale_spread
    # the direction is known to ~ sigma Z / (f B) = 0.3 * 5 / (400 * 0.4) = 0.009 rad per match and the
    # scale to the same share; 3 per-match sigmas of the baseline bound the metric error: 3 * 0.009 * 0.4 m
    assert np.linalg.norm(s * t_unit - t) < 3 * 0.3 * 5.0 / (world.K.fx * 0.4) * 0.4
    # pixel noise alone spreads the per-point scales by about sigma Z / (f B) of the scale (<= 0.009 here); a
    # rotation 5 deg off moves each point by ~0.09 rad x 4 m = 0.35 m, so its scales disagree beyond 3x that
    noise = 3 * 0.3 * 5.0 / (world.K.fx * 0.4)
    _, _, wrong = metric_scale(world.K, world.rot_y(5.0) @ R_est, t_unit, uv_a[inl], uv_b[inl], depth)
    assert spread < noise < wrong


def test_sift_on_two_rendered_views_recovers_the_motion():
    img_a, img_b, X_a, R, t = world.two_views(yaw_deg=3.0, baseline_m=0.3)
    full = np.ones(img_a.shape, bool)
    res = relative_pose_sift(img_a, img_b, full, full, world.K, X_a)
    assert res.ok, res.reason
    # patches are drawn at rounded pixels: +-0.5 px quantisation (sigma 0.29 px) plus SIFT's own sub-pixel
    # error, say 0.5 px; the matched-point test's bounds with sigma 0.5 px: 3 * 0.5 / f rad and
    # 3 * 0.5 * Z / (f B) * B for Z = 5 m
    assert _rot_err_deg(res.R, R) < math.degrees(3 * 0.5 / world.K.fx)
    assert np.linalg.norm(res.t - t) < 3 * 0.5 * 5.0 / world.K.fx
    assert res.inliers >= 50


def test_matches_stay_inside_the_masks():
    img_a, img_b, *_ = world.two_views()
    left = np.zeros(img_a.shape, bool)
    left[:, : world.K.width // 2] = True
    uv_a, uv_b = sift_matches(img_a, img_b, left, left, 0.8)
    assert len(uv_a) > 10
    assert (uv_a[:, 0] < world.K.width / 2).all() and (uv_b[:, 0] < world.K.width / 2).all()


def test_no_3d_point_in_the_mask_means_no_metric_scale():
    img_a, img_b, X_a, *_ = world.two_views()
    full = np.ones(img_a.shape, bool)
    res = relative_pose_sift(img_a, img_b, full, full, world.K, X_a[X_a[:, 2] > 99])  # no point at all
    assert not res.ok and "masked 3D points" in res.reason and np.isnan(res.t).all()


def test_box_mask_covers_the_pixels_inside_each_box():
    m = box_mask(np.array([[9.5, 19.5, 12.5, 21.5]]), 40, 40)  # outer edges of pixels 10..12 x 20..21
    assert m.sum() == 3 * 2 and m[20:22, 10:13].all()
    assert box_mask(np.array([[9.5, 19.5, 12.5, 21.5]]), 40, 40, margin_px=1.0).sum() == 5 * 4
    assert not box_mask(np.zeros((0, 4)), 8, 8).any()


@pytest.mark.parametrize("case, match", [
    ("sizes", r"images a 640x480 px and b 320x480 px differ in size"),
    ("empty", r"mask b is empty"),
    ("points", r"points_a must be \(n, 3\)"),
])
def test_bad_input_is_one_line_error(case, match):
    img_a, img_b, X_a, *_ = world.two_views(n=50)
    full = np.ones(img_a.shape, bool)
    mask_b, pts = full, X_a
    if case == "sizes":
        img_b = img_b[:, :320]
    if case == "empty":
        mask_b = np.zeros_like(full)
    if case == "points":
        pts = X_a[:, :2]
    with pytest.raises(InputDataError, match=match) as exc:
        relative_pose_sift(img_a, img_b, full, mask_b, world.K, pts)
    assert "\n" not in str(exc.value)


def _lidar_pair(yaw_deg: float, shift_m: float):
    """Scan a, scan b of the same scene seen after the vehicle moved, the camera-LiDAR extrinsic and the truth."""
    scene = world.post_scene()
    R_l = world.rot_z(yaw_deg)
    t_l = np.array([shift_m, 0.3 * shift_m, 0.0])  # T_lb_la: LiDAR a to LiDAR b
    T_cl = np.eye(4)
    T_cl[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # camera looks along LiDAR y
    T_cl[:3, 3] = [0.25, -0.15, -0.14]
    T_lba = np.eye(4)
    T_lba[:3, :3], T_lba[:3, 3] = R_l, t_l
    T_true = T_cl @ T_lba @ np.linalg.inv(T_cl)
    return scene, scene @ R_l.T + t_l, T_cl, T_true


# Both scans hold the same exact points, so the only error is the 0.1 m voxel grid: each voxel's centroid moves
# by at most half a voxel, the same way for its neighbours, so at worst the fit shifts by 5 cm and turns by
# 5 cm over the scene's 6 m radius (0.5 deg).
_T_TOL_M, _R_TOL_DEG = 0.05, math.degrees(0.05 / 6.0)


def test_icp_recovers_a_small_motion_as_the_camera_pose():
    scan_a, scan_b, T_cl, T_true = _lidar_pair(yaw_deg=2.0, shift_m=0.2)
    res = relative_pose_icp(scan_a, scan_b, T_cl)
    assert res.ok, res.reason
    assert _rot_err_deg(res.R, T_true[:3, :3]) < _R_TOL_DEG
    assert np.linalg.norm(res.t - T_true[:3, 3]) < _T_TOL_M


def test_fpfh_recovers_a_motion_beyond_icp_reach():
    scan_a, scan_b, T_cl, T_true = _lidar_pair(yaw_deg=25.0, shift_m=1.5)
    res = relative_pose_fpfh(scan_a, scan_b, T_cl)
    assert res.ok, res.reason
    assert _rot_err_deg(res.R, T_true[:3, :3]) < _R_TOL_DEG
    assert np.linalg.norm(res.t - T_true[:3, 3]) < _T_TOL_M


def test_scan_bridges_move_the_result_to_the_frames():
    scan_a, _, T_cl, _ = _lidar_pair(0.0, 0.0)
    S_b = np.eye(4)
    S_b[:3, 3] = [0.04, 0.0, 0.0]  # camera b moved 4 cm between its scan's stamp and its frame's
    res = relative_pose_icp(scan_a, scan_a, T_cl, scan_to_frame_b=S_b)
    assert np.allclose(res.t, [0.04, 0.0, 0.0], atol=1e-6) and np.allclose(res.R, np.eye(3), atol=1e-6)
