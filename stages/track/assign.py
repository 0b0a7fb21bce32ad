"""Gated one-to-one assignment (Hungarian) shared by every tracker."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def assign(cost: np.ndarray, max_cost: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-cost one-to-one matching of rows to columns, keeping only pairs with ``cost <= max_cost``.

    ``cost (n, m)`` may hold ``inf`` for forbidden pairs. Returns ``(pairs (k, 2), unmatched_rows,
    unmatched_cols)``; pairs are ``(row, col)`` sorted by row.
    """
    cost = np.asarray(cost, np.float64)
    n, m = cost.shape
    if n == 0 or m == 0:
        return np.zeros((0, 2), np.int64), np.arange(n), np.arange(m)
    allowed = np.isfinite(cost) & (cost <= max_cost)
    # forbidden pairs get a cost no allowed assignment can reach, then are dropped after solving
    big = (np.abs(cost[allowed]).max() if allowed.any() else 0.0) * (min(n, m) + 1) + max_cost + 1.0
    rows, cols = linear_sum_assignment(np.where(allowed, cost, big))
    keep = allowed[rows, cols]
    pairs = np.stack([rows[keep], cols[keep]], axis=1).astype(np.int64)
    un_r = np.setdiff1d(np.arange(n), pairs[:, 0])
    un_c = np.setdiff1d(np.arange(m), pairs[:, 1])
    return pairs, un_r, un_c


def pairwise_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances ``(n, m)`` between points ``a (n, 2)`` and ``b (m, 2)``."""
    a = np.asarray(a, np.float64).reshape(-1, 2)
    b = np.asarray(b, np.float64).reshape(-1, 2)
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
