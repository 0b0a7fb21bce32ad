"""Training targets of one crop on the stride-4 grid: a Gaussian centre heatmap and per-cell box targets.

Each true box puts a Gaussian of ``sigma = max(min_sigma, sigma_per_size * sqrt(w h) / stride)`` cells on
the cell holding its centre, which is exactly 1 (the focal loss's positive); a cell keeps the largest value
over the boxes. A cell whose centre lies inside a box regresses that box (the one of largest Gaussian value
there), weighted by that value, so the cells NMS competes with near a peak also give good boxes.
"""

from __future__ import annotations

import numpy as np

from stages.detect.train.model import STRIDE

MIN_SIGMA = 0.5
"""smallest Gaussian sigma [cells]"""
SIGMA_PER_SIZE = 0.12
"""Gaussian sigma per box size [cells per cell of sqrt(w h)]: ~1 cell for a 32 px apple"""


def crop_targets(boxes: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``heat (g, g)``, ``box (4, g, g)`` target ``x1, y1, x2, y2`` [px] and ``weight (g, g)`` for a
    ``size x size`` crop, ``g = size / STRIDE``."""
    g = size // STRIDE
    heat = np.zeros((g, g), np.float32)
    box = np.zeros((4, g, g), np.float32)
    weight = np.zeros((g, g), np.float32)
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    if not len(b):
        return heat, box, weight
    centre = (np.arange(g) + 0.5) * STRIDE
    cx, cy = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2
    ix, iy = np.clip((cx // STRIDE).astype(int), 0, g - 1), np.clip((cy // STRIDE).astype(int), 0, g - 1)
    sigma = np.maximum(MIN_SIGMA, SIGMA_PER_SIZE * np.sqrt((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])) / STRIDE)
    dx = np.arange(g)[None, :] - ix[:, None]                                  # (M, g)
    dy = np.arange(g)[None, :] - iy[:, None]
    gauss = np.exp(-(dy[:, :, None] ** 2 + dx[:, None, :] ** 2) / (2 * sigma[:, None, None] ** 2))  # (M, g, g)
    heat[:] = gauss.max(0)
    inside = ((centre[None, None, :] > b[:, 0, None, None]) & (centre[None, None, :] < b[:, 2, None, None])
              & (centre[None, :, None] > b[:, 1, None, None]) & (centre[None, :, None] < b[:, 3, None, None]))
    score = np.where(inside, gauss, 0.0)
    best = score.argmax(0)
    weight[:] = score.max(0)
    box[:] = b[best].transpose(2, 0, 1)
    return heat, box, weight
