"""Which views of a track the DLT and RANSAC use: at most ``max_views``, spread evenly over the track."""

from __future__ import annotations

import numpy as np


def spread_views(start: np.ndarray, count: np.ndarray, max_views: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices ``(T, max_views)`` into the flat observation arrays and their validity mask.

    A track of ``n`` observations keeps ``m = min(n, max_views)`` of them at evenly spaced positions
    ``round(k (n - 1) / (m - 1))``, ``k = 0 .. m - 1``: first and last view always, so the selection spans
    the track's whole baseline instead of its first ``max_views`` frames. Positions are distinct because
    their spacing is at least one. Padding entries (``k >= m``) point at the track's first row.
    """
    start = np.asarray(start, np.int64)
    count = np.asarray(count, np.int64)
    m = np.minimum(count, max_views)
    k = np.arange(max_views)[None, :]
    step = np.where(m > 1, (count - 1) / np.maximum(m - 1, 1), 0.0)[:, None]
    pos = np.rint(k * step).astype(np.int64)
    valid = k < m[:, None]
    idx = start[:, None] + np.where(valid, pos, 0)
    return idx, valid
