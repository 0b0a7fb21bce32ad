"""Axis-aligned boxes ``(x1, y1, x2, y2)`` in image pixels: IoU matrices, centres and conversions."""

from __future__ import annotations

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of every box of ``a (n, 4)`` with every box of ``b (m, 4)``: ``(n, m)``.

    Boxes are ``x1, y1, x2, y2`` in pixels with ``x2 >= x1``, ``y2 >= y1``; degenerate
    (zero-area) pairs have IoU 0.
    """
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def paired_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU ``(k,)`` of box ``a[i]`` with box ``b[i]`` (both ``(k, 4)``, as :func:`iou_matrix`)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = ix * iy
    union = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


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
