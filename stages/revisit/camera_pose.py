"""Paper 002's camera relative pose: masked SIFT matches, the essential matrix by RANSAC, recoverPose, metric scale.

Steps (§2.5-2.6): SIFT keypoints inside the fruit/trunk masks of both frames and Lowe's ratio test; the
essential matrix by RANSAC with the iteration count of Eq. 22 and the paper's 1 px threshold; recoverPose's
cheirality check picks the one of four (R, t) decompositions with the points in front of both cameras; the
masked 3D points of frame a turn the unit translation into metres (:mod:`stages.revisit.scale`).
"""

from __future__ import annotations

import logging

import numpy as np

from schemas.errors import InputDataError
from schemas.types import Intrinsics
from stages.common.projection import pixel_rays
from stages.revisit.config import DEFAULT_CONFIG, RevisitConfig
from stages.revisit.features import sift_matches
from stages.revisit.ransac import ransac_iterations
from stages.revisit.result import RelativePose
from stages.revisit.scale import keypoint_depths, metric_scale

log = logging.getLogger(__name__)


def _check_inputs(img_a: np.ndarray, img_b: np.ndarray, mask_a: np.ndarray, mask_b: np.ndarray,
                  points_a: np.ndarray) -> None:
    if img_a.shape[:2] != img_b.shape[:2]:
        raise InputDataError(f"revisit: images a {img_a.shape[1]}x{img_a.shape[0]} px and b "
                             f"{img_b.shape[1]}x{img_b.shape[0]} px differ in size; one camera K serves both")
    for name, m in (("a", mask_a), ("b", mask_b)):
        if m.shape != img_a.shape[:2]:
            raise InputDataError(f"revisit: mask {name} is {m.shape[1]}x{m.shape[0]} px, its image "
                                 f"{img_a.shape[1]}x{img_a.shape[0]} px")
        if not m.any():
            raise InputDataError(f"revisit: mask {name} is empty (no fruit/trunk pixel): no keypoint can be kept")
    if points_a.ndim != 2 or points_a.shape[1] != 3:
        raise InputDataError(f"revisit: points_a must be (n, 3) [m, camera a], got shape {points_a.shape}")


def linear_essential(K: Intrinsics, uv_a: np.ndarray, uv_b: np.ndarray) -> np.ndarray:
    """The eight-point least-squares E (Eq. 18) of all given matches, on the essential manifold (singular values
    1, 1, 0): ``x_b^T E x_a = 0`` in normalised coordinates (Eq. 16)."""
    xa, xb = pixel_rays(K, uv_a), pixel_rays(K, uv_b)
    A = (xb[:, :, None] * xa[:, None, :]).reshape(-1, 9)
    E = np.linalg.svd(A)[2][-1].reshape(3, 3)
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def essential_pose(K: Intrinsics, uv_a: np.ndarray, uv_b: np.ndarray,
                   config: RevisitConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``R (3, 3)``, unit ``t (3,)`` and the inlier flags ``(n,)`` (RANSAC inlier and in front of both
    cameras) from matched pixels. The RANSAC runs Eq. 22's iteration count with the five-point solver; its
    inliers then give the eight-point least-squares E (Eq. 18, the paper's validation points used as
    measurements), whose cheirality-checked decomposition is the answer."""
    import cv2

    iters = ransac_iterations(config.confidence, config.outlier_ratio, config.sample_size)
    try:
        E, inl = cv2.findEssentialMat(uv_a, uv_b, K.K, cv2.RANSAC, config.confidence, config.threshold_px, iters)
    except cv2.error as exc:  # a degenerate sample (e.g. all matches on a line) stops OpenCV's polynomial solver
        log.info("revisit: findEssentialMat failed on %d matches: %s", len(uv_a), str(exc).splitlines()[-1])
        E, inl = None, None
    if E is None or inl is None or inl.sum() < 8:
        return np.eye(3), np.zeros(3), np.zeros(len(uv_a), bool)
    E = linear_essential(K, uv_a[inl.ravel() > 0], uv_b[inl.ravel() > 0])
    _, R, t, inl = cv2.recoverPose(E, uv_a, uv_b, K.K, mask=np.ascontiguousarray(inl))
    return R, t.ravel(), inl.ravel() > 0


def relative_pose_sift(img_a: np.ndarray, img_b: np.ndarray, mask_a: np.ndarray, mask_b: np.ndarray,
                       K: Intrinsics, points_a: np.ndarray, config: RevisitConfig = DEFAULT_CONFIG) -> RelativePose:
    """Camera b's pose relative to camera a, ``X_b = R X_a + t`` with ``t`` [m], by paper 002's method.

    ``img_*``: BGR or grey images of one camera ``K``; ``mask_*``: ``(H, W) bool`` fruit/trunk masks;
    ``points_a (n, 3)``: 3D points [m] in camera a's optical frame (refined landmarks seen in a, or a LiDAR
    scan through the extrinsic); only those projecting inside ``mask_a`` give the scale. Too few matches,
    inliers or scale points give ``ok=False`` with the reason; malformed inputs raise InputDataError.
    """
    points_a = np.asarray(points_a, np.float64)
    _check_inputs(img_a, img_b, mask_a, mask_b, points_a)
    uv_a, uv_b = sift_matches(img_a, img_b, mask_a, mask_b, config.ratio)
    if len(uv_a) < config.min_matches:
        return RelativePose.failed(f"{len(uv_a)} ratio-test matches inside the masks (need {config.min_matches})")
    R, t_unit, inl = essential_pose(K, uv_a, uv_b, config)
    if inl.sum() < config.min_inliers:
        return RelativePose.failed(f"{int(inl.sum())} essential-matrix inliers in front of both cameras "
                                   f"(need {config.min_inliers})", int(inl.sum()))
    depth = keypoint_depths(K, points_a, mask_a, uv_a[inl], config.depth_radius_px)
    s, n, spread = metric_scale(K, R, t_unit, uv_a[inl], uv_b[inl], depth)
    if n < config.min_scale_points or not s > 0:
        return RelativePose(R, np.full(3, np.nan), int(inl.sum()), False,
                            f"{n} inliers on masked 3D points (need {config.min_scale_points}), scale {s:.3g} m")
    if not spread <= config.max_scale_spread:  # the points disagree on the scale: a wrong (R, t) fits them all badly
        return RelativePose(R, s * t_unit, int(inl.sum()), False,
                            f"scale spread {spread:.2f} over {n} points (at most {config.max_scale_spread:g})")
    log.debug("revisit: %d matches, %d inliers, %d scale points, scale %.3f m (spread %.2f)", len(uv_a),
              inl.sum(), n, s, spread)
    return RelativePose(R, s * t_unit, int(inl.sum()), True)
