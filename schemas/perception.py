"""Schemas of the detect and track stages: boxes and identities in image pixels."""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

FRAME_ID = Column("frame_id", pa.int64(), "frames.frame_id")
_BOX = (
    Column("x1_px", pa.float32(), "box left", unit="px", frame="image"),
    Column("y1_px", pa.float32(), "box top", unit="px", frame="image"),
    Column("x2_px", pa.float32(), "box right", unit="px", frame="image"),
    Column("y2_px", pa.float32(), "box bottom", unit="px", frame="image"),
)

DETECTIONS = TableSchema(
    "detections",
    "Apple detections per frame, after score threshold and NMS; pixel coordinates of the full image.",
    (
        FRAME_ID,
        Column("det_id", pa.int32(), "detection index within its frame"),
        *_BOX,
        Column("score", pa.float32(), "detector confidence in [0, 1]"),
        Column("class_id", pa.int16(), "class index (0 = apple)"),
    ),
)

TRACKS = TableSchema(
    "tracks",
    "Tracked apples: one row per track and frame where the track exists (visible or propagated).",
    (
        Column("track_id", pa.int64(), "track identity, unique within the run"),
        FRAME_ID,
        Column("u_px", pa.float32(), "track centre x", unit="px", frame="image"),
        Column("v_px", pa.float32(), "track centre y", unit="px", frame="image"),
        *_BOX,
        Column("visible", pa.bool_(), "the tracker considers the apple visible in this frame"),
        Column("source", pa.string(), "'detected' (box refreshed by a detection) or 'propagated' (tracked only)"),
        Column("score", pa.float32(), "score of the associated detection (null when propagated)", nullable=True),
    ),
)
