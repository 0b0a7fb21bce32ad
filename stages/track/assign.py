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
    return pairs, _others(n, pairs[:, 0]), _others(m, pairs[:, 1])


def cascade_assign(cost: np.ndarray, max_cost: float, level: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`assign` level by level: rows of the lowest ``level (n,)`` choose among all columns first, each
    next level among the columns still free (DeepSORT's matching cascade).

    A track's predicted position grows less certain with every frame since its last detection, and a
    minimum-cost matching then lets an uncertain track take a detection that a fresher neighbour explains
    better (the pair of costs sums lower after the swap). With ``level`` = frames since the last detection,
    the freshest tracks are served first. Returns ``(pairs (k, 2), unmatched_rows, unmatched_cols)`` as
    :func:`assign`, pairs sorted by row.
    """
    cost = np.asarray(cost, np.float64)
    n, m = cost.shape
    level = np.asarray(level).reshape(n)
    free = np.ones(m, bool)
    found = []
    # a level none of whose rows may take any column matches nothing: skip it
    for lv in np.unique(level[(np.isfinite(cost) & (cost <= max_cost)).any(axis=1)]):
        rows, cols = np.flatnonzero(level == lv), np.flatnonzero(free)
        if not len(cols):
            break
        pairs, _, _ = assign(cost[np.ix_(rows, cols)], max_cost)
        if len(pairs):
            found.append(np.stack([rows[pairs[:, 0]], cols[pairs[:, 1]]], axis=1))
            free[cols[pairs[:, 1]]] = False
    pairs = np.concatenate(found) if found else np.zeros((0, 2), np.int64)
    pairs = pairs[np.argsort(pairs[:, 0], kind="stable")].astype(np.int64)
    return pairs, _others(n, pairs[:, 0]), np.flatnonzero(free)


def _others(n: int, taken: np.ndarray) -> np.ndarray:
    """The indices ``0 .. n - 1`` not in ``taken``, ascending (``np.setdiff1d`` without its sort)."""
    rest = np.ones(n, bool)
    rest[taken] = False
    return np.flatnonzero(rest)


def pairwise_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances ``(n, m)`` between points ``a (n, 2)`` and ``b (m, 2)``."""
    a = np.asarray(a, np.float64).reshape(-1, 2)
    b = np.asarray(b, np.float64).reshape(-1, 2)
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))


def segment_distance(centre: np.ndarray, spread: np.ndarray, points: np.ndarray, radius: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Distances ``(n, m)`` [px] from ``points (m, 2)`` to ``n`` uncertain positions, and for each pair the
    most plausible position ``(n, m, 2)``.

    Position ``i`` is ``centre[i]`` give or take ``radius`` in every direction and, in addition, anywhere
    along ``centre[i] +- spread[i]`` (a depth uncertainty moves an expected apple along the image
    motion). The distance is the Mahalanobis distance under the covariance ``radius^2 I + s s^T``,
    times ``radius`` so it reads in pixels: ``d^2 = |e|^2 - (e.s)^2 / (radius^2 + |s|^2)`` for the offset
    ``e``. Across ``s`` it is the plain distance, along it an offset of ``|s|`` counts as about
    ``radius``; with ``s = 0`` it is the Euclidean distance, so a gate at ``radius`` is the usual one. The
    most plausible position is the point of the segment nearest the offset's projection.
    """
    centre = np.asarray(centre, np.float64).reshape(-1, 2)
    spread = np.asarray(spread, np.float64).reshape(-1, 2)
    points = np.asarray(points, np.float64).reshape(-1, 2)
    e = points[None, :, :] - centre[:, None, :]
    ss = (spread ** 2).sum(-1)[:, None]
    es = np.einsum("nmk,nk->nm", e, spread)
    d2 = (e ** 2).sum(-1) - es ** 2 / (radius ** 2 + ss)
    t = np.clip(es / np.maximum(ss, 1e-12), -1.0, 1.0) * (ss > 0)
    nearest = centre[:, None, :] + t[..., None] * spread[:, None, :]
    return np.sqrt(np.maximum(d2, 0.0)), nearest
