"""Greedy one-to-one matching of two point sets: closest pairs first, within a radius.

The greedy matching takes the pairs within the radius in increasing distance and keeps a pair when
neither of its points is taken yet. The same matching is built here in rounds, each vectorised: a
pair that is the closest remaining pair of both its points is one the greedy pass keeps (every pair
that could take one of its points comes later), so every round keeps all such pairs, drops the pairs
touching their points and repeats. Ties in distance are broken by one fixed order of the candidate
pairs, so the result is deterministic.
"""

from __future__ import annotations

import numpy as np


def _first_of_each(keys: np.ndarray) -> np.ndarray:
    """Mask ``(K,)`` of the first occurrence of every value of ``keys``."""
    first = np.zeros(len(keys), bool)
    first[np.unique(keys, return_index=True)[1]] = True
    return first


def greedy_match(a: np.ndarray, b: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches of points ``a (N, D)`` to points ``b (M, D)`` [m], closest pairs first.

    Only pairs at most ``radius_m`` apart (Euclidean) are candidates; every candidate is considered, however
    many lie within the radius of one point. Returns index arrays ``(K,)`` int64 into ``a`` and ``b``, in
    increasing pair distance (the order the greedy pass accepts them).
    """
    from scipy.spatial import cKDTree

    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pairs = cKDTree(a).sparse_distance_matrix(cKDTree(b), radius_m, output_type="ndarray")
    order = np.argsort(pairs["v"], kind="stable")
    ia, jb = pairs["i"][order].astype(np.int64), pairs["j"][order].astype(np.int64)
    rank = np.arange(len(order))
    i, j = ia, jb
    taken_a, taken_b = np.zeros(len(a), bool), np.zeros(len(b), bool)
    kept = []
    while len(rank):
        # the remaining pairs are in rank order, so a point's first pair is its closest
        win = _first_of_each(i) & _first_of_each(j)
        kept.append(rank[win])
        taken_a[i[win]] = True
        taken_b[j[win]] = True
        free = ~(taken_a[i] | taken_b[j])
        i, j, rank = i[free], j[free], rank[free]
    keep = np.sort(np.concatenate(kept)) if kept else np.zeros(0, np.int64)
    return ia[keep], jb[keep]
