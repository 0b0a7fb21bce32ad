"""Reductions over segments of flat arrays (one segment per track or frame), without Python loops."""

from __future__ import annotations

import numpy as np


def segment_mean(values: np.ndarray, seg: np.ndarray, n: int) -> np.ndarray:
    """Mean ``(n, ...)`` of ``values (N, ...)`` over each segment id in ``seg (N,)``; empty segments give NaN."""
    cnt = np.bincount(seg, minlength=n).astype(np.float64)
    flat = values.reshape(len(values), int(np.prod(values.shape[1:])))
    sums = np.stack([np.bincount(seg, weights=flat[:, k], minlength=n) for k in range(flat.shape[1])], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = sums / cnt[:, None]
    return out.reshape((n,) + values.shape[1:])


def segment_max(values: np.ndarray, seg: np.ndarray, n: int, mask: np.ndarray | None = None) -> np.ndarray:
    """Maximum ``(n,)`` of ``values (N,)`` per segment over the masked entries; empty segments give -inf."""
    out = np.full(n, -np.inf)
    keep = np.ones(len(values), bool) if mask is None else mask
    np.maximum.at(out, seg[keep], values[keep])
    return out


def segment_median(values: np.ndarray, seg: np.ndarray, n: int, mask: np.ndarray | None = None) -> np.ndarray:
    """Median ``(n,)`` of ``values (N,)`` per segment over the masked entries; empty segments give NaN."""
    keep = np.flatnonzero(np.ones(len(values), bool) if mask is None else mask)
    v, s = values[keep], seg[keep]
    order = np.lexsort((v, s))
    v = v[order]
    cnt = np.bincount(s, minlength=n)
    first = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    out = np.full(n, np.nan)
    has = cnt > 0
    lo = first[has] + (cnt[has] - 1) // 2
    hi = first[has] + cnt[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out
