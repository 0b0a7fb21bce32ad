"""Keyframes and row segments from the scan stamps and the fused trajectory.

A scan becomes a keyframe each time the travelled distance passes a multiple of the spacing. Its heading is
the direction of travel over a window of the path either side; where the heading turns faster than a
threshold per metre the keyframe is in a headland turn (segment -1), and every straight stretch between
turns is one row segment, numbered in driving order. The corridor offset is the keyframe's position across
the dominant row direction (the mean heading of the straight keyframes, taken modulo 180 deg), measured
from the first segment's line, so two passes of one corridor share it to within the driver's wander.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.placerec.config import PlacerecConfig


@dataclass(frozen=True)
class Keyframes:
    """The keyframes of one run (all arrays ``(K,)`` except ``xyz (K, 3)``)."""

    scan_id: np.ndarray
    stamp_ns: np.ndarray
    xyz: np.ndarray
    """ENU camera centre at the scan stamp [m]"""
    heading_deg: np.ndarray
    travel_m: np.ndarray
    segment_id: np.ndarray
    corridor_offset_m: np.ndarray

    @property
    def n(self) -> int:
        return len(self.scan_id)

    @property
    def segments(self) -> int:
        return int(self.segment_id.max()) + 1 if self.n and (self.segment_id >= 0).any() else 0


def positions_at(stamps_ns: np.ndarray, pose_stamps_ns: np.ndarray, pose_xyz: np.ndarray,
                 max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose positions linearly interpolated at ``stamps_ns`` and whether each had poses within ``max_gap_s``."""
    order = np.argsort(pose_stamps_ns, kind="stable")
    ps, pxyz = pose_stamps_ns[order], pose_xyz[order]
    if len(ps) < 2:
        return np.zeros((len(stamps_ns), 3)), np.zeros(len(stamps_ns), bool)
    i = np.clip(np.searchsorted(ps, stamps_ns), 1, len(ps) - 1)
    t0, t1 = ps[i - 1], ps[i]
    ok = (stamps_ns >= t0) & (stamps_ns <= t1) & ((t1 - t0) <= max_gap_s * 1e9)
    f = ((stamps_ns - t0) / np.maximum(t1 - t0, 1))[:, None]
    return pxyz[i - 1] + f * (pxyz[i] - pxyz[i - 1]), ok


def select_keyframes(scan_id: np.ndarray, stamp_ns: np.ndarray, pose_stamps_ns: np.ndarray, pose_xyz: np.ndarray,
                     cfg: PlacerecConfig) -> Keyframes:
    """Keyframes of the scans ``(scan_id, stamp_ns)`` (one entry per scan, stamp order) along the fused poses."""
    xyz, ok = positions_at(stamp_ns, pose_stamps_ns, pose_xyz, cfg.max_pose_gap_s)
    sid, st, xyz = scan_id[ok], stamp_ns[ok], xyz[ok]
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1))]) if len(st) \
        else np.zeros(0)
    marks = np.floor(travel / cfg.keyframe_spacing_m).astype(np.int64)
    keep = np.flatnonzero(np.concatenate([[True], np.diff(marks) > 0])) if len(st) else np.zeros(0, np.int64)
    heading, turn = _heading(xyz[:, :2], travel, keep, cfg.heading_window_m)
    segment = _segments(turn > cfg.turn_deg_per_m)
    offset = _corridor_offset(xyz[keep, :2], heading, segment)
    return Keyframes(scan_id=sid[keep], stamp_ns=st[keep], xyz=xyz[keep], heading_deg=heading, travel_m=travel[keep],
                     segment_id=segment, corridor_offset_m=offset)


def _heading(xy: np.ndarray, travel: np.ndarray, keep: np.ndarray, window_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Heading at each keyframe [deg] (the chord over +-window of travel) and its turn rate [deg/m]."""
    if not len(keep):
        return np.zeros(0), np.zeros(0)
    s = travel[keep]
    lo = np.clip(np.searchsorted(travel, s - window_m), 0, len(travel) - 1)
    hi = np.clip(np.searchsorted(travel, s + window_m), 0, len(travel) - 1)
    d = xy[hi] - xy[lo]
    h = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    # turn rate: heading change between the chords behind and ahead of the keyframe, over the window
    mid = np.clip(np.searchsorted(travel, s), 0, len(travel) - 1)
    back, ahead = xy[mid] - xy[lo], xy[hi] - xy[mid]
    dh = np.degrees(np.arctan2(back[:, 0] * ahead[:, 1] - back[:, 1] * ahead[:, 0], (back * ahead).sum(1)))
    span = np.maximum(travel[hi] - travel[lo], 1e-9)
    return h, np.abs(dh) / span


def _segments(turning: np.ndarray) -> np.ndarray:
    """Straight stretches numbered 0, 1, ... in order; keyframes in turns get -1."""
    straight = ~turning
    start = straight & np.concatenate([[True], ~straight[:-1]]) if len(straight) else straight
    return np.where(straight, np.cumsum(start) - 1, -1).astype(np.int32)


def _corridor_offset(xy: np.ndarray, heading_deg: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """Position across the dominant row direction, from the first segment's mean line [m] (0 without segments)."""
    straight = segment >= 0
    if not straight.any():
        return np.zeros(len(xy))
    # headings taken modulo 180 deg: doubling the angle makes opposite passes agree
    a = np.radians(2 * heading_deg[straight])
    axis = 0.5 * np.arctan2(np.sin(a).mean(), np.cos(a).mean())
    normal = np.array([-np.sin(axis), np.cos(axis)])
    across = xy @ normal
    return across - across[segment == segment[straight][0]].mean()
