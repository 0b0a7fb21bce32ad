"""Tests of the synthetic yield world itself (tests/worlds/yieldmap.py): boxes are the projected spheres."""

from __future__ import annotations

import numpy as np
import pytest

from stages.yieldmap.size import silhouette_extent
from tests.worlds.yieldmap import FX, make_world


def test_world_boxes_are_the_projected_spheres():
    w = make_world(rows=2, trees_per_row=3, seed=1)
    obs = w.observations
    lm = w.landmarks_refined
    assert obs.num_rows > 0 and lm.num_rows > 0
    tid = obs.column("track_id").to_numpy()
    assert np.bincount(np.unique(tid, return_inverse=True)[1]).min() >= 5
    # an apple at the image centre shows a box of 2 r f / sqrt(z^2 - r^2), the on-axis silhouette
    r, z = 0.04, 2.0
    assert silhouette_extent(r, 0.0, z, FX) == pytest.approx(2 * r * FX / np.sqrt(z * z - r * r), rel=1e-12)
    # ... and off-axis the silhouette is stretched by sqrt(x^2 + z^2) / z to first order in r / z
    x = z  # 45 degrees
    assert silhouette_extent(r, x, z, FX) == pytest.approx(2 * r * FX / z * np.sqrt(2), rel=(r / z) ** 2 * 2)


def test_world_is_deterministic_for_a_seed():
    a, b = make_world(seed=3), make_world(seed=3)
    assert a.landmarks_refined.equals(b.landmarks_refined)
    assert a.observations.equals(b.observations)
    assert not make_world(seed=4).landmarks_refined.equals(a.landmarks_refined)
