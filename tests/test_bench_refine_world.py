"""bench/refine.py's paper-scale world with apples seen from both corridors: each closure pair is one apple's two
tracks, one from each side of its wall (what the refine stage's cross-side closures hold together)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.refine import make_world


@pytest.fixture(scope="module")
def world():
    return make_world(scale=0.2, seed=3, shared=0.1)


def test_each_closure_pair_is_one_apple_seen_from_its_wall_s_two_sides(world):
    t = world["tracks"]
    tid, fid = t.column("track_id").to_numpy(), t.column("frame_id").to_numpy()
    cam_y = world["true_C"][:, 1]
    pairs = world["closure_tracks"]
    seen = [(np.isin(a, tid) and np.isin(b, tid)) for a, b in pairs.tolist()]
    assert np.mean(seen) > 0.5  # most shared apples are in view of both passes
    n_face = int(pairs.min())
    walls = 3.5 + 7.0 * np.arange(4)  # the walls' centre lines (the bench's 3.5 m lanes, every second one)
    for (a, b), ok in zip(pairs.tolist(), seen, strict=True):
        if not ok:
            continue
        apple_y = world["apples"][n_face + (a - n_face) // 2, 1]
        wall_y = walls[np.argmin(np.abs(walls - apple_y))]
        assert abs(apple_y - wall_y) <= 0.03
        assert (cam_y[fid[tid == a]] < wall_y).all() and (cam_y[fid[tid == b]] > wall_y).all()


def test_the_face_apples_keep_one_track_each_from_their_own_corridor(world):
    t = world["tracks"]
    tid = t.column("track_id").to_numpy()
    n_face = int(world["closure_tracks"].min())
    face = tid < n_face
    assert face.any()
    # a face apple's track id is its apple index, and its apple lies within 0.25 m of a wall
    walls = 3.5 + 7.0 * np.arange(4)
    y = world["apples"][tid[face], 1]
    assert np.abs(y[:, None] - walls[None]).min(1).max() <= 0.25 + 1e-9
