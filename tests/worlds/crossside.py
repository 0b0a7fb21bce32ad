"""A wall of apples seen from both of its sides, for refine's cross-side pairing.

Pass 1 drives east along y = 0 looking north at a canopy wall at y = 2 m; pass 2 drives back west along
y = 4 m looking south at the same wall. Every apple is seen by both passes (no occlusion), each pass
following it with one track. The apples are isolated ones and clusters of three touching apples (centres
one 8 cm fruit diameter apart). Pass 2's fused poses and GNSS priors share a misalignment (a GNSS bias
that differs between the two passes), so that its landmarks sit beside pass 1's by that offset.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyarrow as pa

from tests.worlds.triangulate import K, R_NORTH, frame_poses_table, project, tracks_table

R_SOUTH = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
"""optical axes in ENU looking south: x -> west, y -> down, z -> south"""
DIAMETER_M = 0.08
"""fruit diameter: touching apples' centres are this far apart [m]"""


class CrossSideWorld(NamedTuple):
    """True apples ``X (N, 3)`` [m, ENU], the tracks, the fused ``frame_poses`` and each track's apple."""

    X: np.ndarray
    tracks: pa.Table
    frame_poses: pa.Table
    apple_of: dict[int, int]
    clustered: np.ndarray
    """``(N,)`` the apple has a touching neighbour"""


def cross_side_world(misalignment_m=(0.05, 0.0, 0.03), seed: int = 5) -> CrossSideWorld:
    """60 frames per pass, 6 cm apart; 0.5 px pixel noise; pass 2 misaligned by ``misalignment_m`` [m, ENU]."""
    rng = np.random.default_rng(seed)
    n = 60
    x = np.arange(n) * 0.06
    C1 = np.stack([x, np.zeros(n), np.full(n, 1.5)], 1)
    C2 = np.stack([x[::-1], np.full(n, 4.0), np.full(n, 1.5)], 1)
    R = np.concatenate([np.repeat(R_NORTH[None], n, 0), np.repeat(R_SOUTH[None], n, 0)])
    C = np.vstack([C1, C2])
    single = np.stack([np.linspace(0.6, 3.0, 7), 2.0 + rng.uniform(-0.05, 0.05, 7), rng.uniform(1.1, 1.9, 7)], 1)
    seeds = np.stack([np.linspace(0.9, 2.7, 4), np.full(4, 2.0), rng.uniform(1.2, 1.7, 4)], 1)
    # three touching apples per cluster: one beside the seed (along the row), one above it
    cluster = np.concatenate([seeds, seeds + [DIAMETER_M, 0, 0], seeds + [0, 0, DIAMETER_M]])
    X = np.vstack([single, cluster])
    uv, z = project(R, C, X)
    inside = (z > 0) & (uv[..., 0] > 0) & (uv[..., 0] < K.width) & (uv[..., 1] > 0) & (uv[..., 1] < K.height)
    f, a = np.nonzero(inside)
    side = (f >= n).astype(np.int64)
    tid = a + 1000 * side  # one track per apple and pass
    order = np.lexsort((f, tid))
    f, a, tid = f[order], a[order], tid[order]
    obs = uv[f, a] + rng.normal(0.0, 0.5, (len(f), 2))
    tracks = tracks_table(tid, f, obs, z[f, a])
    shift = np.where((np.arange(2 * n) >= n)[:, None], np.asarray(misalignment_m, float)[None], 0.0)
    prior = C + shift + rng.normal(0.0, 0.01, C.shape)
    fp = frame_poses_table(R, C + shift, prior)
    clustered = np.r_[np.zeros(len(single), bool), np.ones(len(cluster), bool)]
    return CrossSideWorld(X, tracks, fp, dict(zip(tid.tolist(), a.tolist())), clustered)
