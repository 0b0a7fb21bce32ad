"""Schemas of the branches stage: the branch capsules and their clearance to the vehicle's swept volume."""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema, enu_xyz

CAPSULES = TableSchema(
    "branch_capsules",
    "Branch obstacles as capsules (a centreline segment and a radius) in the run's ENU frame, with the signed"
    " clearance d = min |c - x| - r - m of the centreline to the vehicle's swept volume along the refined drive"
    " (paper 000 Eq. 6); one row per capsule, in the Morton order of its first token.",
    (
        Column("capsule_id", pa.int64(), "capsule number, 0-based"),
        *enu_xyz("centreline start", "start_"),
        *enu_xyz("centreline end", "end_"),
        Column("radius_m", pa.float64(), "radius: median orthogonal distance of its map points from the axis",
               unit="m"),
        Column("length_m", pa.float64(), "centreline length", unit="m"),
        Column("confidence", pa.float64(), "mean linearity x neighbourhood completeness of its tokens, 0-1"),
        Column("uncertainty_m", pa.float64(), "RMS distance of its tokens from the axis", unit="m"),
        Column("clearance_m", pa.float64(), "signed clearance d to the swept volume (negative: the branch, grown by"
               " the margin, intersects it)", unit="m"),
        Column("stamp_ns", pa.int64(), "stamp of the refined pose of the closest approach (-1 without poses)",
               unit="ns"),
        Column("n_tokens", pa.int32(), "geometry tokens (adaptive cells) supporting the capsule"),
        Column("n_points", pa.int32(), "LiDAR map points of those tokens"),
        Column("hazard", pa.bool_(), "clearance below branches.vehicle.hazard_clearance_m"),
    ),
)
