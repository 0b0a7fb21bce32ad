"""Fruit-coloured pixels: a redness map relative to the foliage and a hysteresis mask of blush regions.

Redness is ``q = (R - G) / (R + G + 1)``: independent of brightness (shadowed and sunlit blush score
alike) and, unlike hue, stable for the desaturated pink of ripening fruit. On the AppleBBCH81 training
split it separates apple from background pixels about as well as any single channel of HSV or Lab
(ROC AUC 0.91 against 0.88 for Lab a*). Thresholds apply to ``q - q_ref``, where ``q_ref`` is the
median redness of the green-dominant pixels (foliage, grass): a colour cast moves both together.
"""

from __future__ import annotations

import numpy as np

def ellipse(size: int) -> np.ndarray:
    """The ``size x size`` elliptic structuring element (uint8) of the morphology and peak windows."""
    import cv2

    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def redness(image: np.ndarray) -> np.ndarray:
    """``(R - G) / (R + G + 1)`` of a BGR uint8 image ``(H, W, 3)`` as float32 ``(H, W)`` in ``(-1, 1)``."""
    import cv2

    _, g, r = cv2.split(image)
    num = cv2.subtract(r, g, dtype=cv2.CV_32F)
    den = cv2.add(r, g, dtype=cv2.CV_32F)
    den += np.float32(1.0)
    return np.divide(num, den, out=num)


def foliage_reference(image: np.ndarray, q: np.ndarray, clamp: tuple[float, float], default: float) -> float:
    """Median redness of green-dominant pixels (G >= R and G >= B), on every 4th row and column.

    Falls back to ``default`` when fewer than 5 % of the sampled pixels are green-dominant;
    the result is clamped to ``clamp`` (a frame filled with fruit must not raise it).
    """
    sub = image[::4, ::4]
    green = (sub[..., 1] >= sub[..., 2]) & (sub[..., 1] >= sub[..., 0])
    values = q[::4, ::4][green]
    ref = float(np.median(values)) if values.size >= 0.05 * green.size and values.size else float(default)
    return min(max(ref, clamp[0]), clamp[1])


def fruit_mask(image: np.ndarray, seed: float, grow: float, clamp: tuple[float, float], default: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Blush regions of a BGR image: ``(relative redness float32 (H, W), mask uint8 (H, W) in {0, 1})``.

    Hysteresis: pixels ``q - q_ref >= grow`` form regions (after a 3x3 opening removes speckle), and
    a region is kept only if it holds a pixel with ``q - q_ref >= seed``. A 5x5 closing then bridges
    thin occluders (stalks, leaf edges) and enclosed holes (specular highlights) are filled.
    """
    import cv2

    q = redness(image)
    rel = q - np.float32(foliage_reference(image, q, clamp, default))
    weak = cv2.morphologyEx((rel >= grow).astype(np.uint8), cv2.MORPH_OPEN, ellipse(3))
    n, labels = cv2.connectedComponents(weak, connectivity=8)
    seeded = np.zeros(n, bool)
    seeded[labels[rel >= seed]] = True
    seeded[0] = False
    mask = cv2.morphologyEx(np.take(seeded.view(np.uint8), labels), cv2.MORPH_CLOSE, ellipse(5))
    return rel, fill_holes(mask)


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` (uint8 0/1) with every background region not connected to the image border set to 1."""
    import cv2

    h, w = mask.shape
    canvas = np.zeros((h + 2, w + 2), np.uint8)
    canvas[1:-1, 1:-1] = mask
    cv2.floodFill(canvas, None, (0, 0), 2)
    return (canvas[1:-1, 1:-1] != 2).astype(np.uint8)
