"""Scan Context (Kim & Kim, IROS 2018): an egocentric polar grid of maximum heights, its ring key, and the
column-shift distance that makes it invariant to the sensor's heading.

A scan's points are binned by range into ``rings`` and by azimuth into ``sectors``; each bin holds the
highest point's height (plus an offset so the ground is positive; empty bins 0). A yaw rotation of the
sensor rolls the columns, so two contexts are compared at the best column shift: the mean over columns,
both non-empty, of the cosine distance between them. The ring key (each ring's mean) does not depend on
the heading at all and pre-selects the candidates that the full distance re-ranks.
"""

from __future__ import annotations

import numpy as np

from stages.placerec.config import ScanContextConfig


def scan_context(xyz: np.ndarray, cfg: ScanContextConfig) -> np.ndarray:
    """The ``(rings, sectors)`` float32 Scan Context of points ``xyz (N, 3)`` in the sensor frame [m]."""
    xyz = np.asarray(xyz, np.float32)
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    keep = np.flatnonzero((r > 0) & (r < cfg.max_range_m) & np.isfinite(xyz[:, 2]))  # NaN r fails both tests
    x, y, z, r = xyz[keep, 0], xyz[keep, 1], xyz[keep, 2], r[keep]
    ring = np.minimum((r * np.float32(cfg.rings / cfg.max_range_m)).astype(np.int64), cfg.rings - 1)
    az = np.arctan2(y, x) % np.float32(2 * np.pi)
    sector = np.minimum((az * np.float32(cfg.sectors / (2 * np.pi))).astype(np.int64), cfg.sectors - 1)
    sc = np.zeros(cfg.rings * cfg.sectors, np.float32)
    np.maximum.at(sc, ring * cfg.sectors + sector, np.maximum(z + np.float32(cfg.height_offset_m), 0))
    return sc.reshape(cfg.rings, cfg.sectors)


def ring_key(sc: np.ndarray) -> np.ndarray:
    """Mean of each ring ``(..., rings)``: heading-invariant, the vector the index holds [m]."""
    return np.asarray(sc, np.float32).mean(axis=-1)


def _unit_columns(sc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns scaled to unit length ``(..., rings, sectors)`` and whether each column is non-empty."""
    n = np.linalg.norm(sc, axis=-2, keepdims=True)
    return sc / np.maximum(n, 1e-12), n[..., 0, :] > 0


def shift_distance(query: np.ndarray, cands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column-shift distance of ``query (R, S)`` to each of ``cands (K, R, S)``, and the best shift [sectors].

    ``d(q, c) = min_s mean_j (1 - cos(q_j, c_{j - s}))`` over columns ``j`` non-empty in both; the shift
    ``s`` with ``q ~ roll(c, s)`` is the heading change from candidate to query in sectors. A pair with no
    common non-empty column is at distance 1. Empty columns scale to zero vectors, so the sum of cosines and
    the count of common columns are both circular cross-correlations over the sectors, computed for every
    shift at once with real FFTs.
    """
    q, qv = _unit_columns(np.asarray(query, np.float64))
    c, cv = _unit_columns(np.asarray(cands, np.float64))
    S = q.shape[-1]
    # sum_r sum_j q[r, j] c[k, r, j - s] = irfft(sum_r Q_r * conj(C_kr))[s]
    cos_sum = np.fft.irfft((np.fft.rfft(q, axis=-1)[None] * np.conj(np.fft.rfft(c, axis=-1))).sum(1), n=S)
    count = np.rint(np.fft.irfft(np.fft.rfft(qv.astype(float))[None] * np.conj(np.fft.rfft(cv.astype(float))), n=S))
    dist = np.where(count > 0, 1.0 - cos_sum / np.maximum(count, 1), 1.0)
    best = dist.argmin(-1)
    return dist[np.arange(len(dist)), best], best
