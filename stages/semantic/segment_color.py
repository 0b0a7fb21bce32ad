"""Backend ``color``: per-pixel fruit / wood / leaf / background from chromaticity and local texture, no weights.

Each class has a margin past its threshold; the pixel takes the first class that applies in the order
background (dark or sky), fruit (redness), leaf (green dominance), wood (the brown rest, smooth), and its
confidence is ``0.5 + 0.5 tanh(gain * margin)``. Brown pixels of high local contrast are leaf shadow, not bark.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import MapClass
from stages.semantic.config import ColorSegmenterConfig
from stages.semantic.masks import Masks


class ColorSegmenter:
    """``segment(image_bgr) -> Masks`` from colour alone."""

    def __init__(self, config: ColorSegmenterConfig):
        self.c = config

    def segment(self, image: np.ndarray) -> Masks:
        import cv2

        c = self.c
        img = cv2.blur(image, (c.blur_px, c.blur_px)).astype(np.float32)
        b, g, r = cv2.split(img)  # contiguous planes: the per-pixel arithmetic runs at full stride
        s = b + g + r + 1.0
        redness = (r - g) / (r + g + 1.0)
        green = (g - np.maximum(r, b)) / s
        blue = (b - np.maximum(r, g)) / s
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32)
        k = (c.texture_px, c.texture_px)
        texture = np.sqrt(np.maximum(cv2.blur(grey * grey, k) - cv2.blur(grey, k) ** 2, 0.0))

        cls = np.full(grey.shape, int(MapClass.WOOD), np.int8)
        margin = (c.wood_max_texture - texture) / c.wood_max_texture
        for klass, m in ((MapClass.LEAF, green - c.leaf_green), (MapClass.FRUIT, redness - c.fruit_redness)):
            on = m > 0
            cls[on] = int(klass)
            margin = np.where(on, m, margin)
        shadow = (cls == MapClass.WOOD) & (texture > c.wood_max_texture)
        cls[shadow] = int(MapClass.LEAF)
        margin = np.where(shadow, (texture - c.wood_max_texture) / c.wood_max_texture, margin)
        bg = (np.maximum(np.maximum(b, g), r) < c.dark_value) | (blue > c.sky_blue)  # img.max(-1), 20x faster
        cls[bg] = int(MapClass.GROUND)
        conf = 0.5 + 0.5 * np.tanh(c.confidence_gain * np.abs(margin))
        return Masks(cls, conf.astype(np.float32))
