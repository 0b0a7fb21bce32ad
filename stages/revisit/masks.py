"""Image masks of the fruit/trunk evidence: detection boxes rasterised, optionally grown by a margin."""

from __future__ import annotations

import numpy as np


def box_mask(boxes_px: np.ndarray, height: int, width: int, margin_px: float = 0.0) -> np.ndarray:
    """``(height, width) bool`` mask, True at the pixels whose centre lies inside any box ``(n, 4)``
    ``x1, y1, x2, y2`` [px] grown by ``margin_px``; pixel ``c``'s centre is at ``c``, so a box spanning the
    outer edges of pixels 10..12 (``9.5 .. 12.5``) covers exactly those."""
    mask = np.zeros((height, width), bool)
    b = np.asarray(boxes_px, np.float64).reshape(-1, 4)
    if not len(b):
        return mask
    x1 = np.clip(np.ceil(b[:, 0] - margin_px), 0, width).astype(int)
    y1 = np.clip(np.ceil(b[:, 1] - margin_px), 0, height).astype(int)
    x2 = np.clip(np.floor(b[:, 2] + margin_px) + 1, 0, width).astype(int)
    y2 = np.clip(np.floor(b[:, 3] + margin_px) + 1, 0, height).astype(int)
    for c0, r0, c1, r1 in zip(x1, y1, x2, y2):  # a few dozen boxes per frame; slicing does the work
        mask[r0:r1, c0:c1] = True
    return mask
