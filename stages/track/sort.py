"""Tracker ``sort``: SORT (Bewley et al., 2016), a constant-velocity Kalman filter per box + IoU Hungarian.

Each frame every track's filter predicts its box; detections are matched to the
predictions by maximum total IoU (pairs below the IoU threshold rejected) and
update their track; unmatched detections start tracks; a track unmatched for
more than ``max_age_frames`` is deleted. A track is reported in a frame when it
was matched there and has ``min_hits`` consecutive matches (every track is
reported during the first ``min_hits`` frames), with the filtered box.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from stages.common.boxes import iou_matrix
from stages.track.assign import assign
from stages.track.base import FrameInput
from stages.track.boxes import centres
from stages.track.config import SortConfig
from stages.track.kalman import SortKalman
from stages.track.rows import RowBuffer, TrackRows


class SortTracker:
    """SORT with its published parameters (IoU 0.3, max age 1, min hits 3)."""

    needs_images: ClassVar[bool] = False

    def __init__(self, config: SortConfig):
        self.cfg = config
        self.kf = SortKalman()
        self.ids = np.zeros(0, np.int64)
        self.since_update = np.zeros(0, np.int64)
        self.streak = np.zeros(0, np.int64)
        self.score = np.zeros(0)
        self.next_id = 0
        self.frames = 0
        self.buf = RowBuffer()

    def step(self, frame: FrameInput) -> None:
        self.frames += 1
        boxes = np.asarray(frame.boxes, np.float64).reshape(-1, 4)
        scores = np.asarray(frame.scores, np.float64).reshape(-1)
        pred = self.kf.predict()
        self.streak[self.since_update > 0] = 0
        self.since_update += 1
        valid = np.isfinite(pred).all(axis=1)
        if not valid.all():
            self._keep(valid)
            pred = pred[valid]
        pairs, _, un_det = assign(1.0 - iou_matrix(pred, boxes), 1.0 - self.cfg.iou_threshold)
        ti, di = pairs[:, 0], pairs[:, 1]
        self.kf.update(ti, boxes[di])
        self.since_update[ti] = 0
        self.streak[ti] += 1
        self.score[ti] = scores[di]
        self.kf.add(boxes[un_det])
        m = len(un_det)
        self.ids = np.concatenate([self.ids, np.arange(self.next_id, self.next_id + m)])
        self.next_id += m
        self.since_update = np.concatenate([self.since_update, np.zeros(m, np.int64)])
        self.streak = np.concatenate([self.streak, np.zeros(m, np.int64)])
        self.score = np.concatenate([self.score, scores[un_det]])
        out = (self.since_update < 1) & ((self.streak >= self.cfg.min_hits) | (self.frames <= self.cfg.min_hits))
        box = self.kf.to_box(self.kf.x[out])
        n = int(out.sum())
        self.buf.add(frame.frame_id, self.ids[out], centres(box), box, np.ones(n, bool), np.ones(n, bool),
                     self.score[out])
        self._keep(self.since_update <= self.cfg.max_age_frames)

    def _keep(self, mask: np.ndarray) -> None:
        self.kf.keep(mask)
        self.ids, self.since_update = self.ids[mask], self.since_update[mask]
        self.streak, self.score = self.streak[mask], self.score[mask]

    def rows(self) -> TrackRows:
        return self.buf.rows()
