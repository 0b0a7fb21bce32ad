"""Retrieval: each query keyframe's top-k reference keyframes.

Scan Context pre-selects ``candidates`` entries by ring key in the FAISS index and re-ranks them by the
column-shift distance (which also gives the heading change); a learned descriptor is its own key, so the
index's L2 ranking is the answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.placerec.index import search
from stages.placerec.scancontext import shift_distance


@dataclass(frozen=True)
class Matches:
    """``(Q, k)`` reference entry ids (-1: none), descriptor distances and heading shifts [deg] (NaN: none)."""

    ids: np.ndarray
    distance: np.ndarray
    yaw_shift_deg: np.ndarray


def retrieve(index, query_keys: np.ndarray, top_k: int, *, query_sc: np.ndarray | None = None,
             ref_sc: np.ndarray | None = None, candidates: int = 10) -> Matches:
    """Top-``top_k`` matches of every query; pass ``query_sc (Q, R, S)`` and ``ref_sc (N, R, S)`` for Scan Context."""
    if query_sc is None:
        d2, ids = search(index, query_keys, top_k)
        return Matches(ids=ids, distance=np.sqrt(np.maximum(d2, 0)).astype(np.float32),
                       yaw_shift_deg=np.full(ids.shape, np.nan, np.float32))
    _, cand = search(index, query_keys, max(candidates, top_k))
    Q = len(cand)
    ids = np.full((Q, top_k), -1, np.int64)
    dist = np.full((Q, top_k), np.inf, np.float32)
    yaw = np.full((Q, top_k), np.nan, np.float32)
    sectors = query_sc.shape[-1] if Q else 1
    for i in range(Q):
        c = cand[i][cand[i] >= 0]
        if not len(c):
            continue
        d, shift = shift_distance(query_sc[i], ref_sc[c])
        order = np.argsort(d, kind="stable")[:top_k]
        n = len(order)
        ids[i, :n], dist[i, :n] = c[order], d[order]
        yaw[i, :n] = ((shift[order] * 360.0 / sectors + 180.0) % 360.0) - 180.0
    return Matches(ids=ids, distance=dist, yaw_shift_deg=yaw)
