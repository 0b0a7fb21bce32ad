"""Schema of the across-dates comparison of one block: each apple matched, gone, new or unseen."""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema, enu_xyz

STATUSES = ("matched", "gone", "new", "unseen_on_b", "unseen_on_a")
"""matched: the same apple on both dates; gone: on date A, not found on B although B's drive saw its place
(dropped, picked, or missed by the detector on date B: the report's truth section measures which); new: on
date B, not on A although A's drive saw it; unseen_on_b / unseen_on_a: the other date's drive did not see it"""

APPLE_CHANGES = TableSchema(
    "apple_changes",
    "One row per apple of either date of a block: date A's landmark, date B's, or both when re-identified, in date"
    " A's ENU frame (date B's map aligned onto A's), with the radius change between the dates.",
    (
        Column("change_id", pa.int64(), "row number, 0-based"),
        Column("status", pa.string(), "matched, gone, new, unseen_on_b or unseen_on_a (schemas.changes.STATUSES)"),
        Column("apple_id_a", pa.int64(), "date A's apple (its apples.apple_id); -1 when not on date A"),
        Column("apple_id_b", pa.int64(), "date B's apple (its apples.apple_id); -1 when not on date B"),
        *enu_xyz("position in date A's frame (date A's landmark when it has one, else date B's aligned)"),
        Column("easting_m", pa.float64(), "easting in date A's projected CRS", unit="m", frame="projected"),
        Column("northing_m", pa.float64(), "northing in date A's projected CRS", unit="m", frame="projected"),
        Column("latitude_deg", pa.float64(), "geodetic latitude", unit="deg", frame="wgs84"),
        Column("longitude_deg", pa.float64(), "geodetic longitude", unit="deg", frame="wgs84"),
        Column("radius_a_mm", pa.float64(), "radius on date A (null when not on date A)", unit="mm", nullable=True),
        Column("radius_b_mm", pa.float64(), "radius on date B (null when not on date B)", unit="mm", nullable=True),
        Column("growth_mm", pa.float64(), "radius change B - A of a matched apple (null otherwise)", unit="mm",
               nullable=True),
        Column("growth_sd_mm", pa.float64(), "standard deviation of that change: both radii's sd in quadrature",
               unit="mm", nullable=True),
        Column("distance_m", pa.float64(), "distance between the two dates' aligned landmarks of a matched apple",
               unit="m", nullable=True),
        Column("row_id", pa.int32(), "date A's orchard row of the apple (null when none or not on date A)",
               nullable=True),
        Column("tree_id", pa.int64(), "date A's tree of the apple (null when none or not on date A)", nullable=True),
    ),
)
