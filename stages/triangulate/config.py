"""Configuration of the triangulate stage (paper 003, section 3.8, Tables 2 and A2)."""

from __future__ import annotations

from pydantic import Field

from stages.config import StageConfig


class TriangulateConfig(StageConfig):
    """Tracks -> one 3D apple centre per track by DLT + RANSAC, geometric gates, 3D de-duplication."""

    max_views: int = Field(24, ge=2)
    """views per track used by the DLT and RANSAC, spread evenly over the track (Table A2: 24) [views]"""
    ransac_iterations: int = Field(84, ge=1)
    """RANSAC hypotheses per track, each a two-view DLT (Table 2: 84); tracks with fewer distinct view pairs
    than this try every pair instead [hypotheses]"""
    inlier_gate_px: float = Field(10.0, gt=0)
    """an observation is an inlier when its reprojection error is at most this (Table 2: tau_reproj 10 px) [px]"""
    min_depth_m: float = Field(0.0, ge=0)
    """cheirality: an inlier view sees the point at a depth above this (paper: Z_C > 0) [m]"""
    min_observations: int = Field(5, ge=2)
    """tracks with fewer visible, posed observations are rejected (Table 2: L_min 5, Table A2: 5) [observations]"""
    min_inliers: int = Field(3, ge=2)
    """tracks with fewer inlier observations are rejected (Table A2: min. inliers kept 3) [observations]"""
    min_parallax_deg: float = Field(1.2, ge=0)
    """largest angle between two inlier viewing rays must reach this (Table 2: theta_min 1.2 deg) [deg]"""
    max_range_m: float = Field(5.0, gt=0)
    """median camera-to-landmark distance over inlier views must not exceed this (Table 2: d_max 5 m) [m]"""
    max_median_reproj_px: float = Field(20.0, gt=0)
    """median reprojection error over inliers must not exceed this (Table A2: 20 px) [px]"""
    min_baseline_m: float = Field(0.01, ge=0)
    """camera centres of a track spanning less than this count as one viewpoint, which no DLT can resolve;
    1.2 deg of parallax at 0.5 m already needs 1 cm [m]"""
    seed: int = 0
    """seed of the RANSAC pair sampling; results depend on it and on track ids, not on partitioning"""
    tracks_per_partition: int = Field(1024, ge=1)
    """tracks per parallel task; bounds the memory of the vectorised RANSAC (about 1 kB per track and
    hypothesis at 24 views) [tracks]"""
    dedup: bool = True
    """merge landmarks that are the same apple seen in two separate passes (re-entry, two row sides)"""
    fruit_diameter_m: float = Field(0.08, gt=0)
    """nominal fruit diameter (paper 3.10 reference fruit: 8.0 cm) [m]"""
    dedup_fraction: float = Field(0.5, gt=0)
    """landmarks closer than this fraction of fruit_diameter_m whose observation intervals never overlap in
    time are merged; below 1 so that two touching apples (centres one diameter apart) stay apart [1]"""
