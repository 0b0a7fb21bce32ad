"""Schemas of the triangulate and refine stages: apple landmarks and refined poses, in ENU."""

from __future__ import annotations

import pyarrow as pa

from schemas.georef import _ENU_POSE
from schemas.sensors import STAMP
from schemas.table import Column, TableSchema, enu_xyz

TRACK_ID = Column("track_id", pa.int64(), "tracks.track_id; also the landmark id")
_XYZ = enu_xyz("apple centre")

LANDMARKS_INIT = TableSchema(
    "landmarks_init",
    "One row per candidate track: DLT/RANSAC triangulation, gate statistics and the verdict.",
    (
        TRACK_ID,
        *_XYZ,
        Column("n_obs", pa.int32(), "observations of the track"),
        Column("n_inliers", pa.int32(), "RANSAC inlier views"),
        Column("max_parallax_deg", pa.float32(), "largest angle between inlier viewing rays", unit="deg"),
        Column("median_reproj_px", pa.float32(), "median reprojection error over inliers", unit="px"),
        Column("range_m", pa.float32(), "median camera-to-landmark distance over inliers", unit="m"),
        Column("status", pa.string(), "'accepted', 'rejected' or 'merged'"),
        Column("reject_reason", pa.string(), "gate that rejected the track (null when accepted)", nullable=True),
        Column("merged_into", pa.int64(), "track_id this landmark was merged into (null unless merged)",
               nullable=True),
    ),
)

OBSERVATIONS = TableSchema(
    "observations",
    "Every observation of an accepted landmark: image measurement, box size and RANSAC inlier flag.",
    (
        TRACK_ID,
        Column("frame_id", pa.int64(), "frames.frame_id"),
        Column("u_px", pa.float32(), "measured centre x", unit="px", frame="image"),
        Column("v_px", pa.float32(), "measured centre y", unit="px", frame="image"),
        Column("w_px", pa.float32(), "box width", unit="px"),
        Column("h_px", pa.float32(), "box height", unit="px"),
        Column("inlier", pa.bool_(), "RANSAC inlier of the landmark's triangulation"),
    ),
)

POSES_REFINED = TableSchema(
    "poses_refined",
    "Camera-to-ENU pose of every frame after factor-graph refinement, with the correction applied.",
    (
        Column("frame_id", pa.int64(), "frames.frame_id"),
        STAMP,
        *_ENU_POSE,
        Column("dt_m", pa.float64(), "translation change from the initial pose", unit="m"),
        Column("dr_deg", pa.float64(), "rotation change from the initial pose", unit="deg"),
    ),
)

LANDMARKS_REFINED = TableSchema(
    "landmarks_refined",
    "Refined apple landmarks with marginal covariance.",
    (
        TRACK_ID,
        *_XYZ,
        Column("cov_m2", pa.list_(pa.float64(), 9), "marginal covariance of the position, row-major 3x3",
               unit="m^2", frame="enu"),
        Column("n_obs", pa.int32(), "observations (reprojection factors) of the landmark"),
        Column("reproj_before_px", pa.float32(), "median reprojection error before refinement", unit="px"),
        Column("reproj_after_px", pa.float32(), "median reprojection error after refinement", unit="px"),
    ),
)
