"""Schemas of the placerec stage: keyframe descriptors and cross-run candidate pairs."""

from __future__ import annotations

import pyarrow as pa

from schemas.sensors import STAMP
from schemas.table import Column, TableSchema, enu_xyz

DESCRIPTORS = TableSchema(
    "placerec_descriptors",
    "One row per LiDAR keyframe (a scan every keyframe_spacing_m of travel): where it was taken, its row "
    "segment, its place descriptor and the key vector held in the FAISS index (row i is index entry i).",
    (
        Column("keyframe_id", pa.int32(), "keyframe index in stamp order, starting at 0; the FAISS entry id"),
        Column("scan_id", pa.int32(), "lidar.scan_id of the keyframe's scan"),
        STAMP,
        *enu_xyz("camera centre at the scan stamp (fused poses, interpolated)"),
        Column("heading_deg", pa.float64(), "direction of travel, counter-clockwise from east", unit="deg",
               frame="enu"),
        Column("travel_m", pa.float64(), "distance travelled since the first pose", unit="m"),
        Column("segment_id", pa.int32(), "row segment: index of the straight pass in driving order (-1: a turn)"),
        Column("corridor_offset_m", pa.float64(),
               "position across the rows' direction, from the first pass's line (same corridor: within a row "
               "spacing of each other)", unit="m", frame="enu"),
        Column("n_points", pa.int32(), "returns of the scan used by the descriptor"),
        Column("descriptor", pa.list_(pa.float32()),
               "place descriptor: Scan Context row-major rings x sectors [m of height], or the learned global "
               "descriptor"),
        Column("key", pa.list_(pa.float32()),
               "vector in the FAISS index: the Scan Context ring key [m], or the learned descriptor itself"),
    ),
)

CANDIDATES = TableSchema(
    "placerec_candidates",
    "Top-k place-recognition candidates of each query keyframe in the reference run's index (the pairs the "
    "revisit stage verifies).",
    (
        Column("query_keyframe_id", pa.int32(), "keyframe of this run (descriptors.keyframe_id)"),
        Column("query_stamp_ns", pa.int64(), "its scan stamp", unit="ns"),
        Column("reference_keyframe_id", pa.int32(), "keyframe of the reference run"),
        Column("reference_stamp_ns", pa.int64(), "its scan stamp", unit="ns"),
        Column("rank", pa.int32(), "1 = best candidate"),
        Column("distance", pa.float32(),
               "descriptor distance: Scan Context column-shift cosine distance (0..1), or L2 between learned "
               "descriptors"),
        Column("yaw_shift_deg", pa.float32(),
               "heading change from reference to query that best aligns the Scan Contexts (NaN: learned)",
               unit="deg"),
    ),
)
