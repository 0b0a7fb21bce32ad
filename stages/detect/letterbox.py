"""Letterboxing an image into a network input and mapping boxes back to the image.

The YOLO convention: scale by ``gain = min(size / h, size / w)`` (keeping the
aspect ratio), round the scaled size to whole pixels, and pad the remainder
with a constant grey (114) split evenly between the two sides (the extra pixel,
if any, goes to the bottom/right side). The input is ``size x size``, or
``size x height`` for a model exported at a rectangular input (``gain = min(height / h, size / w)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.detect.boxes import clip_boxes


@dataclass(frozen=True)
class Letterbox:
    """How an image of ``width x height`` px was placed in a ``size x size`` network input."""

    width: int
    """source image width [px]"""
    height: int
    """source image height [px]"""
    size: int
    """width of the network input [px] (its side when square)"""
    gain: float
    """network-input pixels per source pixel"""
    left: int
    """padding columns on the left [network px]"""
    top: int
    """padding rows on the top [network px]"""
    inner_width: int
    """width of the scaled image inside the input [network px]"""
    inner_height: int
    """height of the scaled image inside the input [network px]"""
    input_height: int | None = None
    """height of the network input [px]; None: ``size`` (square)"""

    @classmethod
    def fit(cls, width: int, height: int, size: int, input_height: int | None = None) -> "Letterbox":
        out_h = size if input_height is None else input_height
        gain = min(out_h / height, size / width)
        iw, ih = int(round(width * gain)), int(round(height * gain))
        dw, dh = (size - iw) / 2.0, (out_h - ih) / 2.0
        # the -0.1 makes an odd padding put its extra pixel on the bottom/right (YOLO convention)
        left, top = int(round(dw - 0.1)), int(round(dh - 0.1))
        return cls(width, height, size, gain, left, top, iw, ih, input_height)

    def to_source(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes ``(N, 4)`` in network-input pixels -> source-image pixels, clipped to the image."""
        b = np.asarray(boxes, np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = (b[:, [0, 2]] - self.left) / self.gain
        b[:, [1, 3]] = (b[:, [1, 3]] - self.top) / self.gain
        return clip_boxes(b, self.width, self.height)

    def to_input(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes in source-image pixels -> network-input pixels (the inverse of :meth:`to_source`)."""
        b = np.asarray(boxes, np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = b[:, [0, 2]] * self.gain + self.left
        b[:, [1, 3]] = b[:, [1, 3]] * self.gain + self.top
        return b


def letterbox(image: np.ndarray, size: int, pad_value: int = 114, input_height: int | None = None
              ) -> tuple[np.ndarray, Letterbox]:
    """The image ``(H, W, 3)`` uint8 resized into a ``(size, size, 3)`` canvas (``(input_height, size, 3)``
    when given) padded with ``pad_value``."""
    import cv2

    h, w = image.shape[:2]
    lb = Letterbox.fit(w, h, size, input_height)
    if (lb.inner_width, lb.inner_height) != (w, h):
        # bilinear, as in the YOLO training pipelines, so the network sees what it was trained on
        image = cv2.resize(image, (lb.inner_width, lb.inner_height), interpolation=cv2.INTER_LINEAR)
    canvas = np.full((size if input_height is None else input_height, size, image.shape[2]), pad_value, np.uint8)
    canvas[lb.top:lb.top + lb.inner_height, lb.left:lb.left + lb.inner_width] = image
    return canvas, lb
