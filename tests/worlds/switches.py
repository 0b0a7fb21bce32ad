"""A refinement world with tracks that switch from one apple to its touching neighbour, for refine's split.

Pairs of touching apples, centres one 8 cm fruit diameter apart (along the row, up or behind). For each
pair, one track follows the first apple until the middle of its views and then its neighbour (an identity
switch); the neighbour's own track ends where the switch takes it over. The other apples have one track
each, and some of them a touching neighbour with its own track, so that a split can be tested against
neighbours that never switched.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyarrow as pa

from stages.triangulate import TriangulateConfig, triangulate
from tests.worlds.duplicates import apples_along, drifting_fused_poses
from tests.worlds.triangulate import K, camera_table, project, tracks_table, wavy_poses

N_APPLES = 20
"""apples with a track of their own over all their views (the first N_SWITCHED of them lose it to a switch)"""
N_SWITCHED = 6
"""pairs whose first apple's track switches to the neighbour halfway"""
N_PARTNERS = 10
"""apples with a touching neighbour: the first N_SWITCHED switch, the others are tracked apart"""
SWITCH_ID = 1000
"""track ``SWITCH_ID + k``: the neighbour of apple ``k`` until the switch takes it over"""


class SwitchesWorld(NamedTuple):
    """True apples ``X (N, 3)`` [m, ENU], the fused ``frame_poses``, the ``tracks`` (every box a detection), the
    triangulate outputs ``tri``, the true
    apple of every observation row of ``tri["observations_init"]`` and the frame of each switch ``(N_SWITCHED,)``."""

    X: np.ndarray
    frame_poses: pa.Table
    tracks: pa.Table
    tri: dict
    obs_apple: np.ndarray
    switch_frame: np.ndarray


def switches_world(seed: int = 5) -> SwitchesWorld:
    """90 frames along a swaying path (wavy_poses(90, 0.04, 0.15, 8.0)); 1 px pixel noise; the fused poses
    drift and jitter as in tests.worlds.duplicates; triangulation's gates scaled to the camera."""
    rng = np.random.default_rng(seed)
    n_frames = 90
    R, C = wavy_poses(n_frames, 0.04, 0.15, 8.0)
    length = (n_frames - 1) * 0.04
    X = apples_along(rng, N_APPLES, length, 0.2)
    # a switch's neighbour lies beside or above the apple: one behind it (in depth) overlaps it in the image,
    # and no reprojection test can tell the two apart. The neighbours tracked apart lie any way
    beside = np.array([[1.0, 0, 0], [0, 0, 1.0], [0.7, 0, 0.7]])
    anyway = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0], [0.6, 0.8, 0]])
    k = np.arange(N_PARTNERS)
    dirs = np.where((k < N_SWITCHED)[:, None], beside[k % len(beside)], anyway[k % len(anyway)])
    X = np.vstack([X, X[:N_PARTNERS] + 0.08 * dirs])
    uv, z = project(R, C, X)
    inside = (z > 0) & (uv[..., 0] > 0) & (uv[..., 0] < K.width) & (uv[..., 1] > 0) & (uv[..., 1] < K.height)
    rows_f, rows_a, rows_t = [], [], []
    switch_frame = []
    for a in range(len(X)):
        f = np.flatnonzero(inside[:, a])
        if a < N_SWITCHED:
            b = N_APPLES + a
            fb = np.flatnonzero(inside[:, b])
            mid = int(np.median(np.intersect1d(f, fb)))
            switch_frame.append(mid)
            # apple a under its track until the switch, then the neighbour under the same track
            rows_f += [f[f < mid], fb[fb >= mid]]
            rows_a += [np.full((f < mid).sum(), a), np.full((fb >= mid).sum(), b)]
            rows_t += [np.full((f < mid).sum(), a), np.full((fb >= mid).sum(), a)]
            # the neighbour's own track ends where the switch takes it over
            rows_f.append(fb[fb < mid])
            rows_a.append(np.full((fb < mid).sum(), b))
            rows_t.append(np.full((fb < mid).sum(), SWITCH_ID + a))
        elif not N_APPLES <= a < N_APPLES + N_SWITCHED:
            rows_f.append(f)
            rows_a.append(np.full(len(f), a))
            rows_t.append(np.full(len(f), a if a < N_APPLES else SWITCH_ID + a))
    f, a, tid = (np.concatenate(x) for x in (rows_f, rows_a, rows_t))
    obs = uv[f, a] + rng.normal(0.0, 1.0, (len(f), 2))
    tracks = tracks_table(tid, f, obs, z[f, a])
    fp = drifting_fused_poses(rng, R, C)
    # the paper's gates (10 px inlier, 20 px median) are set for the twin's fx of 256 px: at this camera's fx
    # they are as wide, so that, as on the twin, the blend of two touching apples passes them
    scale = K.fx / 256.0
    tri = triangulate(tracks, fp, camera_table(), config=TriangulateConfig(
        dedup=False, inlier_gate_px=10.0 * scale, max_median_reproj_px=20.0 * scale))
    # the true apple of each observation row, found by its track and frame
    key = dict(zip(zip(tid.tolist(), f.tolist()), a.tolist()))
    o = tri["observations_init"]
    obs_apple = np.array([key[(t, fr)] for t, fr in zip(o.column("track_id").to_pylist(),
                                                        o.column("frame_id").to_pylist())])
    return SwitchesWorld(X, fp, tracks, tri, obs_apple, np.array(switch_frame))
