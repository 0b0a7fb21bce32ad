"""Tracker ``bytetrack``: ByteTrack (Zhang et al., 2022), associating every detection box, high and low score.

Per frame: (1) high-score detections are matched to tracked and lost tracks
(Kalman-predicted, cost 1 - IoU, optionally fused with the score); (2) low-score
detections are matched to the tracked tracks still unmatched, which otherwise
become lost; (3) tracks born in the previous frame (unconfirmed) get the remaining
high detections or are removed; (4) remaining detections above the new-track
score start unconfirmed tracks (confirmed at once in the first frame); (5) lost
tracks older than the buffer are removed, and of two tracked/lost tracks that
overlap almost completely the younger one is dropped. Reported: confirmed tracks
updated in the frame, with the filtered box.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from stages.common.boxes import iou_matrix
from stages.track.assign import assign
from stages.track.base import FrameInput
from stages.track.boxes import centres
from stages.track.config import ByteTrackConfig
from stages.track.kalman import XyahKalman
from stages.track.rows import RowBuffer, TrackRows

TRACKED, LOST = 0, 1
_DUPLICATE_COST = 0.15  # ByteTrack's remove_duplicate_stracks: 1 - IoU below this is one object


class ByteTracker:
    """ByteTrack with its published parameters (thresholds 0.5 / 0.1, buffer 30 frames)."""

    needs_images: ClassVar[bool] = False

    def __init__(self, config: ByteTrackConfig):
        self.cfg = config
        self.kf = XyahKalman()
        self.ids = np.zeros(0, np.int64)
        self.x = np.zeros((0, 8))
        self.P = np.zeros((0, 8, 8))
        self.state = np.zeros(0, np.int8)
        self.confirmed = np.zeros(0, bool)
        self.score = np.zeros(0)
        self.start = np.zeros(0, np.int64)
        self.end = np.zeros(0, np.int64)
        self.next_id = 0
        self.frames = 0
        self.buf = RowBuffer()

    def _cost(self, idx: np.ndarray, boxes: np.ndarray, scores: np.ndarray, fuse: bool) -> np.ndarray:
        iou = iou_matrix(self.kf.to_box(self.x[idx]), boxes)
        return 1.0 - (iou * scores[None, :] if fuse else iou)

    def _update(self, idx: np.ndarray, boxes: np.ndarray, scores: np.ndarray) -> None:
        if len(idx) == 0:
            return
        self.x[idx], self.P[idx] = self.kf.update(self.x[idx], self.P[idx], boxes)
        self.state[idx] = TRACKED
        self.confirmed[idx] = True
        self.score[idx] = scores
        self.end[idx] = self.frames

    def step(self, frame: FrameInput) -> None:
        """Track one frame: predict, associate high then low scores, remove the stale, start new tracks."""
        self.frames += 1
        boxes = np.asarray(frame.boxes, np.float64).reshape(-1, 4)
        scores = np.asarray(frame.scores, np.float64).reshape(-1)
        pool, unconfirmed = self._predict()
        left, removed = self._associate(pool, unconfirmed, boxes, scores)
        self._keep(~removed)
        self._births(boxes, scores, left)
        self._remove_duplicates()
        self._emit(frame.frame_id)

    def _predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Confirmed tracked tracks and all lost tracks are predicted and form the pool; returns the pool's
        and the unconfirmed tracked tracks' indices."""
        pool = np.flatnonzero(self.confirmed | (self.state == LOST))
        unconfirmed = np.flatnonzero(~self.confirmed & (self.state == TRACKED))
        if len(pool):
            lost = self.state[pool] == LOST
            x = self.x[pool].copy()
            x[lost, 7] = 0.0  # a lost track's height stops changing
            self.x[pool], self.P[pool] = self.kf.predict(x, self.P[pool])
        return pool, unconfirmed

    def _associate(self, pool: np.ndarray, unconfirmed: np.ndarray, boxes: np.ndarray, scores: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """ByteTrack's three associations; returns the high detections no track took (indices) and the
        tracks to remove (mask): unconfirmed tracks left unmatched and lost tracks past the buffer."""
        cfg = self.cfg
        high = np.flatnonzero(scores >= cfg.track_threshold)
        low = np.flatnonzero((scores >= cfg.low_threshold) & (scores < cfg.track_threshold))
        removed = np.zeros(len(self.ids), bool)
        # first association: high-score detections against the pool
        pairs, un_t, un_h = assign(self._cost(pool, boxes[high], scores[high], cfg.fuse_score), cfg.match_threshold)
        self._update(pool[pairs[:, 0]], boxes[high[pairs[:, 1]]], scores[high[pairs[:, 1]]])

        # second association: low-score detections against the still unmatched tracked tracks
        rest = pool[un_t][self.state[pool[un_t]] == TRACKED]
        pairs2, un_r, _ = assign(self._cost(rest, boxes[low], scores[low], False), cfg.low_match_threshold)
        self._update(rest[pairs2[:, 0]], boxes[low[pairs2[:, 1]]], scores[low[pairs2[:, 1]]])
        self.state[rest[un_r]] = LOST

        # tracks born last frame take the remaining high detections or are removed
        left = high[un_h]
        pairs3, un_u, un_l = assign(self._cost(unconfirmed, boxes[left], scores[left], cfg.fuse_score),
                                    cfg.unconfirmed_match_threshold)
        self._update(unconfirmed[pairs3[:, 0]], boxes[left[pairs3[:, 1]]], scores[left[pairs3[:, 1]]])
        removed[unconfirmed[un_u]] = True

        # lost tracks past the buffer go
        removed |= (self.state == LOST) & (self.frames - self.end > cfg.track_buffer_frames)
        return left[un_l], removed

    def _births(self, boxes: np.ndarray, scores: np.ndarray, left: np.ndarray) -> None:
        """New tracks from the detections ``left`` (indices) confident enough to start one."""
        cfg = self.cfg
        new = left[scores[left] >= cfg.track_threshold + cfg.new_track_margin]
        if not len(new):
            return
        x, P = self.kf.initiate(boxes[new])
        m = len(new)
        self.ids = np.concatenate([self.ids, np.arange(self.next_id, self.next_id + m)])
        self.next_id += m
        self.x, self.P = np.vstack([self.x, x]), np.concatenate([self.P, P])
        self.state = np.concatenate([self.state, np.full(m, TRACKED, np.int8)])
        self.confirmed = np.concatenate([self.confirmed, np.full(m, self.frames == 1)])
        self.score = np.concatenate([self.score, scores[new]])
        self.start = np.concatenate([self.start, np.full(m, self.frames, np.int64)])
        self.end = np.concatenate([self.end, np.full(m, self.frames, np.int64)])

    def _emit(self, frame_id: int) -> None:
        """The frame's rows: the confirmed tracked tracks updated in this frame (or born, in the first)."""
        out = np.flatnonzero((self.state == TRACKED) & self.confirmed & (self.end == self.frames))
        box = self.kf.to_box(self.x[out])
        n = len(out)
        self.buf.add(frame_id, self.ids[out], centres(box), box, np.ones(n, bool), np.ones(n, bool),
                     self.score[out])

    def _remove_duplicates(self) -> None:
        tracked = np.flatnonzero(self.state == TRACKED)
        lost = np.flatnonzero(self.state == LOST)
        if not len(tracked) or not len(lost):
            return
        cost = 1.0 - iou_matrix(self.kf.to_box(self.x[tracked]), self.kf.to_box(self.x[lost]))
        ti, li = np.nonzero(cost < _DUPLICATE_COST)
        drop = np.zeros(len(self.ids), bool)
        age_t = self.frames - self.start[tracked[ti]]
        age_l = self.frames - self.start[lost[li]]
        drop[tracked[ti[age_t <= age_l]]] = True
        drop[lost[li[age_t > age_l]]] = True
        self._keep(~drop)

    def _keep(self, mask: np.ndarray) -> None:
        self.ids, self.x, self.P = self.ids[mask], self.x[mask], self.P[mask]
        self.state, self.confirmed, self.score = self.state[mask], self.confirmed[mask], self.score[mask]
        self.start, self.end = self.start[mask], self.end[mask]

    def rows(self) -> TrackRows:
        return self.buf.rows()
