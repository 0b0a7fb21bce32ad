"""Axis-aligned boxes in image pixels: the ``Detections`` value type, greedy NMS, clipping.

Boxes are ``(x1, y1, x2, y2)`` in pixels of the image they were found in
(x right, y down, origin at the top-left corner of the top-left pixel), with
``x2 >= x1`` and ``y2 >= y1``. Every function is vectorised over boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.common.boxes import iou_matrix


@dataclass(frozen=True)
class Detections:
    """Boxes and scores of one image, in descending score order after :func:`finalize`.

    ``boxes``: ``(N, 4)`` float32 ``x1, y1, x2, y2`` [px, image frame];
    ``scores``: ``(N,)`` float32 confidence in ``[0, 1]``.
    """

    boxes: np.ndarray
    scores: np.ndarray

    def __post_init__(self) -> None:
        b = np.asarray(self.boxes, np.float32).reshape(-1, 4)
        s = np.asarray(self.scores, np.float32).reshape(-1)
        if len(b) != len(s):
            raise ValueError(f"Detections: {len(b)} boxes but {len(s)} scores")
        object.__setattr__(self, "boxes", b)
        object.__setattr__(self, "scores", s)

    @classmethod
    def empty(cls) -> "Detections":
        return cls(np.zeros((0, 4), np.float32), np.zeros(0, np.float32))

    def __len__(self) -> int:
        return len(self.scores)

    def take(self, index: np.ndarray) -> "Detections":
        """The detections selected by an index array or boolean mask."""
        return Detections(self.boxes[index], self.scores[index])


_NMS_MATRIX = 1024
"""up to this many boxes NMS works on the full IoU matrix (8 MB); beyond, box by box"""


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, max_keep: int | None = None) -> np.ndarray:
    """Greedy non-maximum suppression: indices of the kept boxes, highest score first.

    A box is dropped when its IoU with an already kept, higher-scoring box is
    strictly greater than ``iou_threshold`` (the YOLO/torchvision convention).
    Ties in score keep the lower index first, so the result is deterministic.
    """
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    order = np.lexsort((np.arange(len(scores)), -np.asarray(scores, np.float64)))
    limit = len(order) if max_keep is None else int(max_keep)
    if len(order) <= _NMS_MATRIX:
        # one IoU matrix, then a pass over the boxes that survive (cheap for the usual few hundred)
        over = np.triu(iou_matrix(boxes[order], boxes[order]) > iou_threshold, 1)
        alive = np.ones(len(order), bool)
        for i in range(len(order)):
            if alive[i]:
                alive &= ~over[i]
        return order[alive][:limit].astype(np.int64)
    keep: list[int] = []
    while len(order) and len(keep) < limit:
        i = order[0]
        keep.append(int(i))
        rest = order[1:]
        if not len(rest):
            break
        ious = iou_matrix(boxes[i:i + 1], boxes[rest])[0]
        order = rest[ious <= iou_threshold]
    return np.asarray(keep, np.int64)


def clip_boxes(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boxes clipped to the image ``[0, width] x [0, height]`` [px]."""
    b = np.array(boxes, np.float32).reshape(-1, 4)
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, width)
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0, height)
    return b


def finalize(dets: Detections, conf_threshold: float, iou_threshold: float, max_detections: int) -> Detections:
    """Score threshold (``score >= conf_threshold``), then NMS, then at most ``max_detections``, best first."""
    keep = dets.scores >= conf_threshold
    kept = dets.take(keep)
    if not len(kept):
        return Detections.empty()
    return kept.take(nms(kept.boxes, kept.scores, iou_threshold, max_detections))


def to_frame(boxes: np.ndarray, image_size: tuple[int, int], frame_size: tuple[int, int] | None) -> np.ndarray:
    """Boxes in pixels of an image of ``image_size = (width, height)`` that is a reduced decode of a frame of
    ``frame_size``, in frame pixels (as they are when ``frame_size`` is None or the same)."""
    if frame_size is None or tuple(frame_size) == tuple(image_size):
        return boxes
    f = np.array([frame_size[0] / image_size[0], frame_size[1] / image_size[1]] * 2)
    return clip_boxes(np.asarray(boxes, np.float64).reshape(-1, 4) * f, *frame_size)
