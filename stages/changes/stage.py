"""The across-dates comparison of one block: date B's apples aligned onto date A's, re-identified, classified.

Steps: :func:`stages.changes.align.align` (block yaw + translation held near identity by the GNSS prior, then
a local offset field), :func:`stages.changes.match.match` (one-to-one, distance and size), and each unmatched
apple called gone (new) only where the other date's camera saw its place, else unseen.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.changes import APPLE_CHANGES, STATUSES
from schemas.types import Intrinsics
from stages.changes.align import Alignment, align
from stages.changes.config import ChangesConfig
from stages.changes.match import Matches, depth_axes, match, seen_by
from stages.common.frames import RunFrames

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DateMap:
    """One date's apples and drive, all in date A's ENU frame [m]: ``apple_id (N,)``, ``xyz (N, 3)``,
    ``radius_mm``, ``radius_sd_mm`` ``(N,)``, ``row_id``, ``tree_id`` ``(N,)`` (-1 none), camera rotations
    ``R_wc (F, 3, 3)`` and centres ``centre (F, 3)``, intrinsics ``K``."""

    apple_id: np.ndarray
    xyz: np.ndarray
    radius_mm: np.ndarray
    radius_sd_mm: np.ndarray
    row_id: np.ndarray
    tree_id: np.ndarray
    R_wc: np.ndarray
    centre: np.ndarray
    K: Intrinsics


@dataclass(frozen=True)
class Changes:
    """The ``apple_changes`` table, with the alignment and the matches it came from."""

    table: pa.Table
    alignment: Alignment
    matches: Matches


def apple_changes(a: DateMap, b: DateMap, frames_a: RunFrames, config: ChangesConfig) -> Changes:
    """Compare date B with date A (``frames_a``: date A's ENU origin and projected CRS)."""
    al = align(a.xyz, b.xyz, config.align)
    m = match(a.xyz, al.moved, a.radius_mm, b.radius_mm, a.radius_sd_mm, b.radius_sd_mm,
              depth_axes(a.xyz, a.centre), config.match)
    a_seen_by_b = seen_by(a.xyz, al.block_rotation(b.R_wc), al.block(b.centre), b.K, config.coverage)
    b_seen_by_a = seen_by(al.moved, a.R_wc, a.centre, a.K, config.coverage)
    table = _table(a, b, al, m, a_seen_by_b, b_seen_by_a, frames_a)
    status = np.asarray(table.column("status").to_pylist(), object)
    counts = {s: int((status == s).sum()) for s in STATUSES}
    log.info("changes: %d apples on date A, %d on date B: %s; block yaw %.3f deg, shift %s m; growth median %.1f mm",
             len(a.xyz), len(b.xyz), counts, np.degrees(al.yaw_rad), np.round(al.translation_m, 3),
             m.block_growth_mm)
    return Changes(table, al, m)


def _table(a: DateMap, b: DateMap, al: Alignment, m: Matches, a_seen: np.ndarray, b_seen: np.ndarray,
           frames: RunFrames) -> pa.Table:
    """One row per apple of A (matched, gone or unseen on B), then per unmatched apple of B (new or unseen on A)."""
    nA = len(a.xyz)
    matched_b = np.full(nA, -1, np.int64)
    matched_b[m.ia] = m.ib
    dist = np.full(nA, np.nan)
    dist[m.ia] = m.distance_m
    rest = np.setdiff1d(np.arange(len(b.xyz)), m.ib)
    has_b = matched_b >= 0
    status = np.r_[np.where(has_b, "matched", np.where(a_seen, "gone", "unseen_on_b")),
                   np.where(b_seen[rest], "new", "unseen_on_a")].astype(object)
    xyz = np.vstack([a.xyz, al.moved[rest]])
    ra = np.r_[a.radius_mm, np.full(len(rest), np.nan)]
    rb = np.r_[np.where(has_b, b.radius_mm[np.maximum(matched_b, 0)], np.nan), b.radius_mm[rest]]
    sd = np.r_[np.where(has_b, np.hypot(a.radius_sd_mm, b.radius_sd_mm[np.maximum(matched_b, 0)]), np.nan),
               np.full(len(rest), np.nan)]
    en = frames.enu_to_projected(xyz) if len(xyz) else np.zeros((0, 2))
    ll = frames.enu_to_wgs84(xyz) if len(xyz) else np.zeros((0, 3))
    none = np.full(len(rest), -1, np.int64)
    row = np.r_[a.row_id, none]
    tree = np.r_[a.tree_id, none]
    return APPLE_CHANGES.table({
        "change_id": np.arange(len(xyz), dtype=np.int64), "status": pa.array(status.tolist(), pa.string()),
        "apple_id_a": np.r_[a.apple_id, none].astype(np.int64),
        "apple_id_b": np.r_[np.where(has_b, b.apple_id[np.maximum(matched_b, 0)], -1), b.apple_id[rest]]
        .astype(np.int64),
        "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2], "easting_m": en[:, 0], "northing_m": en[:, 1],
        "latitude_deg": ll[:, 0], "longitude_deg": ll[:, 1], "radius_a_mm": _or_null(ra), "radius_b_mm": _or_null(rb),
        "growth_mm": _or_null(rb - ra), "growth_sd_mm": _or_null(sd),
        "distance_m": _or_null(np.r_[dist, np.full(len(rest), np.nan)]),
        "row_id": pa.array(np.where(row >= 0, row, 0).astype(np.int32), mask=row < 0),
        "tree_id": pa.array(np.where(tree >= 0, tree, 0).astype(np.int64), mask=tree < 0),
    }, where="changes apple_changes")


def _or_null(values: np.ndarray) -> pa.Array:
    """float64 values with null where NaN (a value the apple does not have on one of the dates)."""
    return pa.array(np.nan_to_num(values), pa.float64(), mask=np.isnan(values))
