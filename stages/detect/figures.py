"""Per-image evaluation figures: predicted and true boxes drawn over the image (no file I/O here)."""

from __future__ import annotations

import numpy as np

from stages.detect.evaluate import match_image

TRUE_HIT = (255, 255, 0)
"""BGR colour of a true box that a detection matched (cyan)"""
TRUE_MISS = (255, 0, 255)
"""BGR colour of a true box nobody matched (magenta)"""
DET_TP = (0, 220, 0)
"""BGR colour of a detection matching a true box (green)"""
DET_FP = (0, 0, 255)
"""BGR colour of a detection matching no true box (red)"""


def draw_evaluation(image: np.ndarray, boxes: np.ndarray, scores: np.ndarray, truth: np.ndarray, *,
                    iou_threshold: float, score_threshold: float) -> np.ndarray:
    """A copy of the BGR ``image`` with the detections at ``score >= score_threshold`` and the true boxes.

    True boxes are drawn thick (cyan matched, magenta missed), detections thin with their score
    (green hit, red false positive); all boxes ``(N, 4)`` ``x1, y1, x2, y2`` [px].
    """
    import cv2

    keep = np.asarray(scores) >= score_threshold
    boxes, scores = np.asarray(boxes)[keep], np.asarray(scores)[keep]
    tp, matched = match_image(boxes, scores, truth, iou_threshold)
    out = image.copy()
    thick = max(1, round(max(image.shape[:2]) / 320))
    hit = np.zeros(len(truth), bool)
    hit[matched[matched >= 0]] = True
    for b, h in zip(np.asarray(truth).round().astype(int), hit, strict=True):
        cv2.rectangle(out, (b[0], b[1]), (b[2], b[3]), TRUE_HIT if h else TRUE_MISS, thick + 1)
    for b, s, t in zip(boxes.round().astype(int), scores, tp, strict=True):
        colour = DET_TP if t else DET_FP
        cv2.rectangle(out, (b[0], b[1]), (b[2], b[3]), colour, thick)
        cv2.putText(out, f"{s:.2f}", (b[0], max(b[1] - 2, 8)), cv2.FONT_HERSHEY_SIMPLEX, 0.3 * thick, colour, 1,
                    cv2.LINE_AA)
    return out
