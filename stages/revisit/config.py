"""Configuration of the revisit relative pose: SIFT matching, the essential-matrix RANSAC, the metric scale and
the two LiDAR registrations it is compared with."""

from __future__ import annotations

from pydantic import Field

from stages.config import StageConfig


class RevisitConfig(StageConfig):
    """Paper 002 (Liu et al., Sensors 2025, §2.5-2.6) where it gives a value; the cited source otherwise."""

    ratio: float = Field(0.9, gt=0, lt=1)
    """Lowe's ratio test: keep a match whose nearest descriptor distance is below this share of the second
    nearest [ratio]. Paper 002 names the test, not a value; Lowe (IJCV 2004) uses 0.8. Chosen on calib
    (`python -m bench.revisit_pairs --run calib --methods sift --gaps 1 2 3 4 5 --per-gap 8 --max-offset-ms 100
    --reviews 0`, 40 pairs, margin 30 px): success 0.03 (0.7), 0.07 (0.8), 0.15 (0.9)"""
    mask_margin_px: float = Field(30.0, ge=0)
    """grow each detection box by this margin on every side when it becomes a mask [px]. Paper 002 keeps the
    mask itself; the twin's apple boxes (median 14 px) hold too few SIFT keypoints. Chosen on calib (same
    command, ratio 0.8): success 0.00 (0 px), 0.03 (10), 0.07 (30); with ratio 0.9 and depth_radius_px 4:
    0.20 (30), 0.23 (60), 0.25 (the whole image)"""
    min_matches: int = Field(8, ge=5)
    """ratio-test matches inside both masks needed to estimate E (the paper's eight-point minimum) [count]"""
    confidence: float = Field(0.999, gt=0, lt=1)
    """RANSAC confidence q of Eq. 22 (paper 002 gives none; OpenCV's findEssentialMat default) [probability]"""
    outlier_ratio: float = Field(0.5, ge=0, lt=1)
    """assumed outlier ratio e of Eq. 22 (paper 002 gives none; 0.5 allows every other match wrong) [ratio]"""
    sample_size: int = Field(5, ge=5, le=8)
    """points per RANSAC hypothesis, the exponent s of Eq. 22 (the paper's Eq. 22 uses 5: the five-point
    solver OpenCV runs) [count]"""
    threshold_px: float = Field(1.0, gt=0)
    """RANSAC inlier threshold tau on the point-to-epipolar-line distance (paper 002: tau = 1.0) [px]"""
    min_inliers: int = Field(8, ge=5)
    """essential-matrix inliers that also pass recoverPose's cheirality check, needed for success [count]"""
    depth_radius_px: float = Field(4.0, gt=0)
    """an inlier keypoint of frame a takes the depth of the nearest masked 3D point projecting within this
    distance [px] (paper 002 §2.4 accumulates depth per pixel; a 16-beam scan is sparser: on calib, ratio 0.9
    and margin 30 px, success 0.15 at 2 px, 0.20 at 4 px)"""
    min_scale_points: int = Field(15, ge=1)
    """inlier keypoints with a 3D point needed for the metric scale [count] (§2.6 uses two corners of a known
    plane; here the points also vote on the answer: see max_scale_spread)"""
    max_scale_spread: float = Field(0.15, gt=0)
    """largest median absolute deviation of the per-point scales over their median [ratio]: the 3D points of a
    right (R, t) agree on one scale, a wrong one's do not. Chosen with min_scale_points on calib (the answers
    of `bench.revisit_pairs --run calib --methods sift` with and without `--gaps 1 2 3 4 5 --per-gap 8
    --max-offset-ms 100 --reviews 0`, 30 answers): the 8 within 2 deg / 10 % had spreads 0.02-0.14 on 16-178
    points; of the 22 wrong ones, those below 0.15 had at most 14 points"""
    lidar_voxel_m: float = Field(0.1, gt=0)
    """voxel size of the scans before ICP and FPFH [m]"""
    normal_radius_m: float = Field(0.3, gt=0)
    """neighbourhood radius of the point normals (3 voxels) [m]"""
    icp_max_distance_m: float = Field(0.5, gt=0)
    """largest point-to-plane ICP correspondence distance [m]"""
    icp_iterations: int = Field(50, ge=1)
    """ICP iterations [count]"""
    min_fitness: float = Field(0.3, gt=0, le=1)
    """ICP/FPFH success needs this share of source points with a correspondence [ratio]"""
    fpfh_radius_m: float = Field(0.5, gt=0)
    """FPFH feature radius (5 voxels, Open3D's global-registration recipe) [m]"""
    fpfh_max_distance_m: float = Field(0.15, gt=0)
    """FPFH + RANSAC inlier distance (1.5 voxels, Open3D's recipe) [m]"""
    fpfh_iterations: int = Field(100_000, ge=1)
    """FPFH + RANSAC hypotheses at most (Open3D's recipe) [count]"""


DEFAULT_CONFIG = RevisitConfig()
"""the paper's values (the functions' default)"""
