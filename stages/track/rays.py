"""The motion prior's triangulation: running least-squares points of many tracks from their viewing rays.

Frames: poses are camera-to-ENU (``T_wc``) in the optical frame (x right, y down,
z forward); pixels are full-resolution image coordinates. A static point seen
at pixel ``uv_a`` with depth ``z_a`` (camera-a z, metres) in frame ``a`` lies at
``X = c_a + R_a z_a K^-1 [u, v, 1]``; its pixel in frame ``b`` is the projection
of ``X`` with ``T_wc(b)``. Each track's depth starts at the camera-to-row
distance and is replaced by its running triangulation (least-squares point
closest to all its viewing rays) once those rays span the minimum parallax. Poses, projection and rays
are :mod:`stages.common.poses` and :mod:`stages.common.projection`.
"""

from __future__ import annotations

import numpy as np


class RayTriangulator:
    """Running least-squares triangulation of many tracks, one row of accumulators per track.

    For rays ``(c_i, d_i)`` the point closest to all of them solves
    ``sum(I - d_i d_i^T) X = sum(I - d_i d_i^T) c_i``; the sums are kept per track so an
    observation costs O(1). ``first`` keeps each track's first ray, so the parallax (angle
    between the first and the latest ray) says when the solution is well conditioned.
    """

    def __init__(self) -> None:
        self.A = np.zeros((0, 3, 3))
        self.b = np.zeros((0, 3))
        self.first = np.full((0, 3), np.nan)
        self.cos_parallax = np.ones(0)

    def __len__(self) -> int:
        return len(self.b)

    def extend(self, n: int) -> None:
        """Append ``n`` tracks with no observation."""
        self.A = np.concatenate([self.A, np.zeros((n, 3, 3))])
        self.b = np.concatenate([self.b, np.zeros((n, 3))])
        self.first = np.concatenate([self.first, np.full((n, 3), np.nan)])
        self.cos_parallax = np.concatenate([self.cos_parallax, np.ones(n)])

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the tracks selected by ``mask`` (the others ended)."""
        self.A, self.b, self.first, self.cos_parallax = self.A[mask], self.b[mask], self.first[mask], \
            self.cos_parallax[mask]

    def observe(self, idx: np.ndarray, c: np.ndarray, d: np.ndarray) -> None:
        """Add the ray from camera centre ``c (3,)`` along unit directions ``d (k, 3)`` to tracks ``idx (k,)``."""
        if len(idx) == 0:
            return
        P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        self.A[idx] += P
        self.b[idx] += P @ c
        new = np.isnan(self.first[idx, 0])
        self.first[idx[new]] = d[new]
        self.cos_parallax[idx] = np.minimum(self.cos_parallax[idx], np.einsum("ij,ij->i", self.first[idx], d))

    def fold(self, keep: np.ndarray, gone: np.ndarray) -> None:
        """Add the rays of tracks ``gone`` to tracks ``keep`` (index arrays of equal length): the sums
        add up; the parallax becomes the widest of either track's own and the angle between their
        first rays (a lower bound of the union's, kept cheap)."""
        keep, gone = np.asarray(keep, np.int64), np.asarray(gone, np.int64)
        self.A[keep] += self.A[gone]
        self.b[keep] += self.b[gone]
        fk, fg = self.first[keep], self.first[gone]
        both = ~np.isnan(fk[:, 0]) & ~np.isnan(fg[:, 0])
        cross = np.where(both, np.einsum("ij,ij->i", np.nan_to_num(fk), np.nan_to_num(fg)), 1.0)
        self.cos_parallax[keep] = np.minimum.reduce([self.cos_parallax[keep], self.cos_parallax[gone], cross])
        self.first[keep] = np.where(np.isnan(fk[:, :1]), fg, fk)

    def points(self, min_parallax_deg: float, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Triangulated points ``(n, 3)`` [m, ENU] and whether each is usable (parallax reached), of every
        track or of the tracks ``idx`` only (each track's point is solved on its own either way)."""
        sel = slice(None) if idx is None else np.asarray(idx, np.int64)
        ok = self.cos_parallax[sel] <= np.cos(np.radians(min_parallax_deg))
        ok &= ~np.isnan(self.first[sel, 0])
        X = np.full((len(ok), 3), np.nan)
        if ok.any():
            X[ok] = np.linalg.solve(self.A[sel][ok], self.b[sel][ok][:, :, None])[:, :, 0]
        return X, ok & np.isfinite(X).all(1)
