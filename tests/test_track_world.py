"""Tests of the rendered tracker world itself (tests/worlds/track.py): boxes on the red pixels, leaves occlude."""

from __future__ import annotations

import numpy as np

from tests.worlds.track import make_world


def test_apple_boxes_are_where_the_red_pixels_are():
    w = make_world(n_frames=3, n_leaves=0, seed=3)
    img = w.images[1].astype(int)
    red = (img[..., 2] > img[..., 1] + 40)
    for a in np.flatnonzero(w.visibility[1] > 0.99):
        x1, y1, x2, y2 = w.boxes[1][a]
        cu, cv_ = int(round((x1 + x2) / 2)), int(round((y1 + y2) / 2))
        assert red[cv_, cu], f"apple {a} centre pixel is not red"


def test_leaves_hide_apples_and_visibility_is_a_fraction():
    w = make_world(n_frames=10, n_leaves=40, seed=5)
    vis = np.concatenate(w.visibility)
    assert ((vis > 0) & (vis < 0.95)).any(), "some apple must be partly hidden by a leaf"
    assert vis.min() >= 0 and vis.max() <= 1
