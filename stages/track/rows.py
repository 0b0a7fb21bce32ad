"""Track rows as column arrays: what a tracker emits per frame, and the trimming and length filter.

A :class:`TrackRows` holds one row per (track, frame) in column arrays, the same
content as the ``tracks`` artifact before identities are made run-unique. It is
what a partition returns to the driver, so it stays plain numpy (picklable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_FIELDS = ("track_id", "frame_id", "uv", "box", "visible", "detected", "score")


@dataclass(frozen=True)
class TrackRows:
    """Rows of tracks: ``track_id (n,) int64``, ``frame_id (n,) int64``, ``uv (n, 2)`` centre [px],
    ``box (n, 4)`` x1 y1 x2 y2 [px], ``visible (n,) bool``, ``detected (n,) bool`` (box refreshed by a
    detection) and ``score (n,) float`` (the detection's score, NaN when propagated)."""

    track_id: np.ndarray
    frame_id: np.ndarray
    uv: np.ndarray
    box: np.ndarray
    visible: np.ndarray
    detected: np.ndarray
    score: np.ndarray

    @classmethod
    def empty(cls) -> "TrackRows":
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 4)),
                   np.zeros(0, bool), np.zeros(0, bool), np.zeros(0))

    def __len__(self) -> int:
        return len(self.track_id)

    def take(self, idx: np.ndarray) -> "TrackRows":
        """The rows selected by an index or boolean mask."""
        return TrackRows(*(getattr(self, f)[idx] for f in _FIELDS))

    def with_ids(self, track_id: np.ndarray) -> "TrackRows":
        return TrackRows(np.asarray(track_id, np.int64), self.frame_id, self.uv, self.box, self.visible,
                         self.detected, self.score)

    @staticmethod
    def concat(parts: list["TrackRows"]) -> "TrackRows":
        parts = [p for p in parts if len(p)]
        if not parts:
            return TrackRows.empty()
        return TrackRows(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))

    def sorted(self) -> "TrackRows":
        """Rows ordered by track, then frame."""
        return self.take(np.lexsort((self.frame_id, self.track_id)))


class RowBuffer:
    """Collects the rows a tracker emits frame by frame; :meth:`rows` concatenates them once."""

    def __init__(self) -> None:
        self._parts: list[TrackRows] = []

    def add(self, frame_id: int, track_id, uv, box, visible, detected, score) -> None:
        track_id = np.asarray(track_id, np.int64)
        n = len(track_id)
        if n == 0:
            return
        self._parts.append(TrackRows(
            track_id, np.full(n, frame_id, np.int64), np.asarray(uv, np.float64).reshape(n, 2),
            np.asarray(box, np.float64).reshape(n, 4), np.asarray(visible, bool).reshape(n),
            np.asarray(detected, bool).reshape(n), np.asarray(score, np.float64).reshape(n)))

    def rows(self) -> TrackRows:
        return TrackRows.concat(self._parts)


def trim_and_filter(rows: TrackRows, min_length: int) -> tuple[TrackRows, dict]:
    """Drop each track's rows outside its first..last visible frame, then tracks visible in fewer than
    ``min_length`` frames.

    Propagated rows between two visible frames stay (the apple was occluded, not gone). Returns the
    kept rows (sorted by track, frame) and counts ``{"tracks_before", "tracks_short", "rows_trimmed"}``.
    """
    if not len(rows):
        return rows, {"tracks_before": 0, "tracks_short": 0, "rows_trimmed": 0}
    rows = rows.sorted()
    ids, start = np.unique(rows.track_id, return_index=True)
    seg = np.searchsorted(ids, rows.track_id)
    n_vis = np.bincount(seg, weights=rows.visible, minlength=len(ids)).astype(np.int64)
    big = np.iinfo(np.int64).max
    first = np.full(len(ids), big, np.int64)
    last = np.full(len(ids), -big, np.int64)
    np.minimum.at(first, seg[rows.visible], rows.frame_id[rows.visible])
    np.maximum.at(last, seg[rows.visible], rows.frame_id[rows.visible])
    inside = (rows.frame_id >= first[seg]) & (rows.frame_id <= last[seg])
    long_enough = n_vis[seg] >= min_length
    keep = inside & long_enough
    counts = {"tracks_before": int(len(ids)), "tracks_short": int((n_vis < min_length).sum()),
              "rows_trimmed": int((~inside).sum())}
    return rows.take(keep), counts
