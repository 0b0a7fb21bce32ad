"""Schemas of the georef stage: GNSS and poses in the run's local ENU frame."""

from __future__ import annotations

import pyarrow as pa

from schemas.sensors import STAMP, _QUAT
from schemas.table import Column, TableSchema, enu_xyz

_ENU_POSE = (
    *enu_xyz("camera centre"),
    *_QUAT,
)
_PRIOR = (
    Column("prior_x_m", pa.float64(), "ENU translation prior east (null: no prior)", unit="m", frame="enu",
           nullable=True),
    Column("prior_y_m", pa.float64(), "ENU translation prior north", unit="m", frame="enu", nullable=True),
    Column("prior_z_m", pa.float64(), "ENU translation prior up", unit="m", frame="enu", nullable=True),
    Column("prior_sigma_h_m", pa.float64(),
           "horizontal standard deviation the receiver reported for the prior's fixes: the larger of the two "
           "bracketing fixes' sqrt((var_e + var_n) / 2) (null: no prior or covariance type 0, unknown)",
           unit="m", frame="enu", nullable=True),
    Column("prior_sigma_u_m", pa.float64(), "vertical standard deviation reported likewise (null: unknown)",
           unit="m", frame="enu", nullable=True),
    Column("prior_status", pa.int8(), "the lower NavSatStatus.status of the two bracketing fixes (null: no prior)",
           nullable=True),
)

GNSS_ENU = TableSchema(
    "gnss_enu",
    "Every GNSS fix in local ENU (origin in georef.json), with whether it was used and why not.",
    (
        STAMP,
        Column("e_m", pa.float64(), "east", unit="m", frame="enu"),
        Column("n_m", pa.float64(), "north", unit="m", frame="enu"),
        Column("u_m", pa.float64(), "up", unit="m", frame="enu"),
        Column("status", pa.int8(), "NavSatStatus.status of the fix"),
        Column("used", pa.bool_(), "fix passed the status / NaN / outlier checks"),
        Column("reject_reason", pa.string(), "why the fix was dropped (null when used)", nullable=True),
    ),
)

POSES_ENU = TableSchema(
    "poses_enu",
    "Every fused pose mapped into ENU by the displacement-based alignment, with its ENU translation prior.",
    (STAMP, *_ENU_POSE, *_PRIOR),
)

FRAME_POSES = TableSchema(
    "frame_poses",
    "Camera-to-ENU pose of every frame that has one (nearest fused pose), with its translation prior.",
    (Column("frame_id", pa.int64(), "frames.frame_id"), STAMP, *_ENU_POSE, *_PRIOR),
)
