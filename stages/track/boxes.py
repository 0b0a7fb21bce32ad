"""Axis-aligned boxes ``(x1, y1, x2, y2)`` in image pixels: centres, sizes and back (IoU: :mod:`stages.common.boxes`)."""

from __future__ import annotations

import numpy as np


def centres(boxes: np.ndarray) -> np.ndarray:
    """Box centres ``(n, 2)`` in pixels."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    return 0.5 * (boxes[:, :2] + boxes[:, 2:])


def sizes(boxes: np.ndarray) -> np.ndarray:
    """Box widths and heights ``(n, 2)`` in pixels."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    return boxes[:, 2:] - boxes[:, :2]


def from_centre(centre: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Boxes ``(n, 4)`` from centres ``(n, 2)`` and widths/heights ``(n, 2)``."""
    half = 0.5 * np.asarray(size, np.float64)
    c = np.asarray(centre, np.float64)
    return np.concatenate([c - half, c + half], axis=1)
