"""RANSAC hypotheses: minimal view pairs per track, from a counter-based generator (no RNG state).

Pairs depend only on ``(seed, track_id, hypothesis)``, so a track gets the same hypotheses whichever
partition or worker processes it, and a retried task reproduces its result.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser, elementwise on ``uint64`` (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def uniform(seed: int, track_id: np.ndarray, n: int, stream: int) -> np.ndarray:
    """Uniform floats in ``[0, 1)``, shape ``(T, n)``, a pure function of seed, track id, column and stream."""
    base = _mix(np.asarray(track_id).astype(np.uint64) * _GOLDEN + np.uint64(seed % 2**63))
    col = np.arange(n, dtype=np.uint64)[None, :] * np.uint64(2) + np.uint64(stream)
    z = _mix(base[:, None] + (col + np.uint64(1)) * _GOLDEN)
    return (z >> np.uint64(11)).astype(np.float64) * 2.0 ** -53


def _all_pairs(v: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``a < b`` of ``v`` views, ordered by ``b`` then ``a``: the first ``n (n - 1) / 2``
    are exactly the pairs among the first ``n`` views."""
    a, b = np.triu_indices(v, k=1)
    order = np.lexsort((a, b))
    return a[order], b[order]


def view_pairs(n_views: np.ndarray, track_id: np.ndarray, n_hyp: int, max_views: int,
               seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hypothesis view pairs ``(T, H)`` (indices into each track's selected views) and their validity.

    Tracks with at most ``n_hyp`` distinct pairs try each pair once (``H`` columns, the rest invalid);
    longer tracks draw ``n_hyp`` pairs of distinct views uniformly.
    """
    n = np.asarray(n_views, np.int64)
    n_pairs = n * (n - 1) // 2
    a_all, b_all = _all_pairs(max(max_views, 2))
    H = n_hyp
    pad = max(H - len(a_all), 0)
    a_ex = np.concatenate([a_all, np.zeros(pad, np.int64)])[:H]
    b_ex = np.concatenate([b_all, np.zeros(pad, np.int64)])[:H]
    u1 = uniform(seed, track_id, H, 0)
    u2 = uniform(seed, track_id, H, 1)
    i = np.floor(u1 * n[:, None]).astype(np.int64)
    j = np.floor(u2 * np.maximum(n[:, None] - 1, 1)).astype(np.int64)
    j = j + (j >= i)
    exhaustive = (n_pairs <= H)[:, None]
    col = np.arange(H)[None, :]
    a = np.where(exhaustive, a_ex[None, :], i)
    b = np.where(exhaustive, b_ex[None, :], j)
    valid = np.where(exhaustive, col < n_pairs[:, None], n[:, None] >= 2)
    return np.where(valid, a, 0), np.where(valid, b, 0), valid
