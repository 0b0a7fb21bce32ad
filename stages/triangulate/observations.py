"""Visible track observations joined with their frame poses: flat arrays sorted by track, then frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from stages.common.poses import Poses


@dataclass(frozen=True)
class TrackBatch:
    """The observations of a group of tracks, one flat row per observation, grouped by track.

    ``track_id``, ``start``, ``count``: ``(T,)`` per track (its rows are ``start : start + count``).
    ``frame_id`` ``(N,)``; ``uv`` ``(N, 2)`` measured centre [px, image]; ``wh`` ``(N, 2)`` box size [px];
    ``R_wc`` ``(N, 3, 3)`` camera-to-ENU rotation and ``centre`` ``(N, 3)`` camera centre [m, ENU] of the
    observing frame.
    """

    track_id: np.ndarray
    start: np.ndarray
    count: np.ndarray
    frame_id: np.ndarray
    uv: np.ndarray
    wh: np.ndarray
    R_wc: np.ndarray
    centre: np.ndarray

    @property
    def segment(self) -> np.ndarray:
        """Track index ``(N,)`` of every observation row."""
        return np.repeat(np.arange(len(self.track_id)), self.count)

    def take(self, lo: int, hi: int) -> "TrackBatch":
        """Tracks ``lo:hi`` as a batch of their own (picklable, for one partition)."""
        a = int(self.start[lo]) if hi > lo else 0
        b = int(self.start[hi - 1] + self.count[hi - 1]) if hi > lo else 0
        return TrackBatch(self.track_id[lo:hi], self.start[lo:hi] - a, self.count[lo:hi], self.frame_id[a:b],
                          self.uv[a:b], self.wh[a:b], self.R_wc[a:b], self.centre[a:b])


def gather(tracks: pa.Table, frame_poses: pa.Table) -> tuple[TrackBatch, np.ndarray, dict]:
    """Join the visible rows of ``tracks`` with ``frame_poses``.

    Returns the batch of usable observations, every track id of ``tracks`` (sorted, including tracks left
    with no usable observation) and counts of the rows dropped and why.
    """
    tid = tracks.column("track_id").to_numpy()
    all_ids = np.unique(tid)
    vis = tracks.column("visible").to_numpy(zero_copy_only=False).astype(bool)
    fid = tracks.column("frame_id").to_numpy()
    cols = {c: tracks.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
            for c in ("u_px", "v_px", "x1_px", "y1_px", "x2_px", "y2_px")}
    uv = np.stack([cols["u_px"], cols["v_px"]], 1).reshape(-1, 2)
    wh = np.stack([cols["x2_px"] - cols["x1_px"], cols["y2_px"] - cols["y1_px"]], 1).reshape(-1, 2)
    poses = Poses.from_table(frame_poses)
    j, finite_pose = poses.rows(fid)
    has_pose = finite_pose | np.isin(fid, poses.dropped_frame_id)
    finite_uv = np.isfinite(uv).all(1)
    keep = vis & finite_uv & finite_pose
    order = np.flatnonzero(keep)[np.lexsort((fid[keep], tid[keep]))]
    # one observation per (track, frame): a duplicated row would count twice in every gate
    dup = np.zeros(len(order), bool)
    if len(order) > 1:
        dup[1:] = (tid[order][1:] == tid[order][:-1]) & (fid[order][1:] == fid[order][:-1])
    order = order[~dup]
    ids, start, count = np.unique(tid[order], return_index=True, return_counts=True)
    batch = TrackBatch(ids.astype(np.int64), start.astype(np.int64), count.astype(np.int64),
                       fid[order].astype(np.int64), uv[order], wh[order], poses.R_wc[j[order]],
                       poses.centre[j[order]])
    dropped = {"not_visible": int((~vis).sum()), "no_pose": int((vis & ~has_pose).sum()),
               "non_finite_pose": int((vis & has_pose & ~finite_pose).sum()),
               "non_finite_uv": int((vis & finite_pose & ~finite_uv).sum()), "duplicate": int(dup.sum())}
    return batch, all_ids.astype(np.int64), dropped
