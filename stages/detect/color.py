"""Backend ``color``: the classical apple detector that needs no weights (the embedded default).

Steps, on a copy of the frame resized so the expected apple spans ``work_diameter_px`` (or on the frame
decoded straight at 1/2, 1/4 or 1/8 size when that is at most ``decode_upscale_max`` smaller):
1. blush mask by hysteresis on redness relative to the foliage (:mod:`stages.detect.color_mask`);
2. one candidate per inscribed circle of the mask, splitting touching fruit
   (:mod:`stages.detect.color_split`);
3. size filter, boxes scaled back to the frame, logistic score (:mod:`stages.detect.color_score`);
4. score threshold, NMS and the detection cap (:func:`stages.detect.boxes.finalize`).

Fully green fruit has no blush and is not found: on the ripening AppleBBCH81 apples (BBCH 81-85)
this bounds the recall; tracking over many frames and views recovers part of it.
"""

from __future__ import annotations

import numpy as np

from stages.common.images import coarsest_reduction
from stages.detect.boxes import Detections, clip_boxes, finalize
from stages.detect.color_mask import fruit_mask
from stages.detect.color_score import design, logit, sigmoid
from stages.detect.color_split import fruit_candidates, fruit_peaks
from stages.detect.config import DetectConfig


def working_image(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` resized to ``size = (width, height)``: area-averaged halvings, then bilinear for the last factor.

    OpenCV's area resampling is fast for exact halving but several times slower for arbitrary
    factors; halving until the remaining factor is above 1/2 keeps the anti-aliasing where it
    matters and costs ~0.5 ms for a 1280x720 frame. A larger size is a bilinear upsampling.
    """
    import cv2

    out = image
    while out.shape[1] >= 2 * size[0] and out.shape[0] >= 2 * size[1]:
        out = cv2.resize(out, (out.shape[1] // 2, out.shape[0] // 2), interpolation=cv2.INTER_AREA)
    if (out.shape[1], out.shape[0]) != size:
        out = cv2.resize(out, size, interpolation=cv2.INTER_LINEAR)
    return out


class ColorDetector:
    """Colour/shape apple detector; ``detect(image_bgr, frame_size) -> Detections`` in frame pixels."""

    def __init__(self, config: DetectConfig):
        self.config = config
        c = config.color
        self.expected_px = float(c.apple_diameter_px or c.fallback_diameter_px)
        """expected apple diameter in the full image [px]"""
        self.scale = min(c.work_diameter_px / self.expected_px, c.max_scale)
        """working-image pixels per frame pixel: the expected apple spans work_diameter_px"""
        self.decode_reduction = coarsest_reduction(self.scale, c.decode_upscale_max)
        """frames may be decoded this many times smaller: the decoded image is then at most ``decode_upscale_max``
        times smaller than the working image, and is worked on as it is when smaller"""

    def reduction_for(self, width: int, height: int) -> int:
        """:attr:`decode_reduction`, whatever the frame's size (the working scale follows the apples' size)."""
        return self.decode_reduction

    def candidates(self, image: np.ndarray, frame_size: tuple[int, int] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """All candidates of a BGR uint8 frame before scoring: ``boxes (K, 4)`` [frame px] and design ``(K, 6)``.

        ``image`` is the frame, or the frame of ``frame_size = (width, height)`` [px] decoded smaller.
        """
        c = self.config.color
        w, h = frame_size or (image.shape[1], image.shape[0])
        s = self.scale
        size = (max(1, round(w * s)), max(1, round(h * s)))
        if image.shape[1] < min(w, size[0]) <= c.decode_upscale_max * image.shape[1]:
            # a reduced decode smaller than the working size by at most decode_upscale_max is worked on as it is
            size, s = (image.shape[1], image.shape[0]), image.shape[1] / w
        small = working_image(image, size)
        sx, sy = small.shape[1] / w, small.shape[0] / h
        rel, mask = fruit_mask(small, c.seed_redness, c.grow_redness, c.reference_range, c.reference_default)
        # a peak smaller than this cannot grow into a box reaching the minimum diameter
        min_r = max(1.0, 0.5 * c.min_diameter * self.expected_px * s / (c.disc_grow * c.box_scale))
        xs, ys, r = fruit_peaks(mask, min_r, c.peak_separation)
        cand = fruit_candidates(mask, rel, xs, ys, r, grow=c.disc_grow, ring_outer=c.ring_outer)
        b = cand.boxes
        centre, half = (b[:, :2] + b[:, 2:]) / 2, (b[:, 2:] - b[:, :2]) / 2 * c.box_scale
        boxes = np.column_stack([centre - half, centre + half]) / np.array([sx, sy, sx, sy])
        boxes = clip_boxes(boxes, w, h).astype(np.float64)
        diameter = np.sqrt(np.clip(boxes[:, 2] - boxes[:, 0], 0, None) * np.clip(boxes[:, 3] - boxes[:, 1], 0, None))
        keep = (diameter >= c.min_diameter * self.expected_px) & (diameter <= c.max_diameter * self.expected_px)
        return boxes[keep], design(cand.features[keep], diameter[keep], self.expected_px)

    def score(self, x: np.ndarray) -> np.ndarray:
        """Scores in ``[0, 1]`` of a design matrix ``(K, 6)``."""
        return sigmoid(logit(x, self.config.color.score_weights))

    def detect(self, image: np.ndarray, frame_size: tuple[int, int] | None = None) -> Detections:
        boxes, x = self.candidates(image, frame_size)
        cfg = self.config
        return finalize(Detections(boxes, self.score(x)), cfg.conf_threshold, cfg.nms_iou, cfg.max_detections)
