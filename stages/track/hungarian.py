"""Tracker ``hungarian``: frame-to-frame IoU matching solved by the Hungarian method (the simplest baseline).

A track's box is its last matched detection; each frame the detections are
matched one-to-one to the live tracks maximising total IoU, pairs below the IoU
threshold rejected. Unmatched detections start tracks; a track unmatched for
more than ``max_age_frames`` frames ends. No motion model, no images.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from stages.common.boxes import iou_matrix
from stages.track.assign import assign
from stages.track.base import FrameInput
from stages.track.boxes import centres
from stages.track.config import BoxTrackerConfig
from stages.track.rows import RowBuffer, TrackRows


class HungarianTracker:
    """IoU + Hungarian frame-to-frame association."""

    needs_images: ClassVar[bool] = False

    def __init__(self, config: BoxTrackerConfig):
        self.cfg = config
        self.ids = np.zeros(0, np.int64)
        self.box = np.zeros((0, 4))
        self.age = np.zeros(0, np.int64)
        self.next_id = 0
        self.buf = RowBuffer()

    def step(self, frame: FrameInput) -> None:
        boxes = np.asarray(frame.boxes, np.float64).reshape(-1, 4)
        scores = np.asarray(frame.scores, np.float64).reshape(-1)
        pairs, _, un_det = assign(1.0 - iou_matrix(self.box, boxes), 1.0 - self.cfg.iou_threshold)
        matched = np.zeros(len(self.ids), bool)
        matched[pairs[:, 0]] = True
        self.box[pairs[:, 0]] = boxes[pairs[:, 1]]
        self.age = np.where(matched, 0, self.age + 1)
        keep = self.age <= self.cfg.max_age_frames
        out_ids = self.ids[pairs[:, 0]]
        self.ids, self.box, self.age = self.ids[keep], self.box[keep], self.age[keep]
        new = np.arange(self.next_id, self.next_id + len(un_det))
        self.next_id += len(un_det)
        self.ids = np.concatenate([self.ids, new])
        self.box = np.vstack([self.box, boxes[un_det]])
        self.age = np.concatenate([self.age, np.zeros(len(un_det), np.int64)])
        ids = np.concatenate([out_ids, new])
        det = np.concatenate([pairs[:, 1], un_det])
        n = len(ids)
        self.buf.add(frame.frame_id, ids, centres(boxes[det]), boxes[det], np.ones(n, bool), np.ones(n, bool),
                     scores[det])

    def rows(self) -> TrackRows:
        return self.buf.rows()
