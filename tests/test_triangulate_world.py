"""Tests of the triangulation row world itself (tests/worlds/triangulate.py): exact projections, long tracks."""

from __future__ import annotations

import numpy as np

from tests.worlds.triangulate import K, project, row_world


def test_world_observations_reproject_exactly():
    w = row_world(noise_px=0.0)
    t = w.tracks
    fid, tid = t.column("frame_id").to_numpy(), t.column("track_id").to_numpy()
    uv, _ = project(w.R, w.C, w.X)
    got = np.stack([t.column("u_px").to_numpy(), t.column("v_px").to_numpy()], 1)
    # u_px / v_px are float32: agreement to float32 resolution at ~1000 px
    assert np.abs(got - uv[fid, tid]).max() < 1e-3


def test_world_every_apple_is_seen_in_many_frames():
    n, step, wall = 40, 0.05, 2.0
    w = row_world(n_frames=n, step_m=step, wall_m=wall)
    counts = np.bincount(w.tracks.column("track_id").to_numpy(), minlength=len(w.X))
    # the nearest apple (wall - 0.2 m) is seen within +-(wall - 0.2) * cx / fx of the camera; apples lie in the
    # middle 80 % of the path, so at least that half-width beyond each one is inside the path on one side
    half = (wall - 0.2) * K.cx / K.fx
    assert counts.min() >= int(min(half, 0.9 * (n - 1) * step) / step)
