"""Nearest-polyline projection of points: which row line a point is closest to, how far, and where along it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_CHUNK = 2_000_000  # points x segments per vectorised step


@dataclass(frozen=True)
class Projection:
    """For each point: index of the nearest line, distance to it [m], arc length along it from its start [m]."""

    line: np.ndarray
    distance_m: np.ndarray
    along_m: np.ndarray


def line_lengths(lines: list[np.ndarray]) -> np.ndarray:
    """Length [m] of each polyline ``(K, 2)``."""
    return np.array([float(np.linalg.norm(np.diff(ln, axis=0), axis=1).sum()) for ln in lines])


def project(points: np.ndarray, lines: list[np.ndarray]) -> Projection:
    """Project ``points (N, 2)`` onto the nearest of ``lines`` (each ``(K >= 2, 2)``, same frame, metres)."""
    points = np.asarray(points, float).reshape(-1, 2)
    n = len(points)
    if not lines or n == 0:
        return Projection(np.full(n, -1), np.full(n, np.inf), np.full(n, np.nan))
    a = np.concatenate([ln[:-1] for ln in lines])
    b = np.concatenate([ln[1:] for ln in lines])
    seg_line = np.concatenate([np.full(len(ln) - 1, i) for i, ln in enumerate(lines)])
    seg_len = np.linalg.norm(b - a, axis=1)
    seg_start = np.concatenate([np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ln, axis=0), axis=1))[:-1]])
                                for ln in lines])
    ab = b - a
    denom = np.where(seg_len > 0, seg_len ** 2, 1.0)
    best_d = np.full(n, np.inf)
    best_seg = np.zeros(n, np.int64)
    best_t = np.zeros(n)
    step = max(1, _CHUNK // max(len(a), 1))
    for s in range(0, n, step):
        p = points[s:s + step, None, :]
        t = np.clip(np.sum((p - a) * ab, axis=-1) / denom, 0.0, 1.0)
        d = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)
        k = np.argmin(d, axis=1)
        rows = np.arange(len(k))
        best_d[s:s + step] = d[rows, k]
        best_seg[s:s + step] = k
        best_t[s:s + step] = t[rows, k]
    along = seg_start[best_seg] + best_t * seg_len[best_seg]
    return Projection(seg_line[best_seg], best_d, along)


def point_at(line: np.ndarray, along_m: np.ndarray) -> np.ndarray:
    """Points ``(M, 2)`` at arc lengths ``along_m`` [m] along polyline ``line (K, 2)`` (clamped to its ends)."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(np.asarray(along_m, float), 0.0, cum[-1])
    x = np.interp(s, cum, line[:, 0])
    y = np.interp(s, cum, line[:, 1])
    return np.column_stack([x, y])
