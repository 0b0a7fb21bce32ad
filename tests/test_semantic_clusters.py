"""Fruit clusters of the semantic map: DBSCAN with the radius gate, and the centre moved behind the seen face."""

from __future__ import annotations

import numpy as np

from stages.semantic.clusters import fruit_clusters
from stages.semantic.config import ClusterConfig


def _cap(centre: np.ndarray, r: float, towards: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` points spread uniformly over the hemisphere of radius ``r`` round ``centre`` facing ``towards``."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    face = (towards - centre) / np.linalg.norm(towards - centre)
    d[d @ face < 0] *= -1
    return centre + r * d


def test_the_offset_moves_a_seen_face_centroid_back_to_the_fruit_centre():
    # an apple of r = 4 cm 1.5 m east of the drive (the y axis), seen from the west: the centroid of a uniform
    # hemisphere lies r / 2 = 2 cm in front of the centre; the 2 cm offset moves it back. 400 points: the
    # centroid's error is ~ r / sqrt(3 n) ~ 1.2 mm per axis, so 4 mm is > 3 sigma
    centre = np.array([1.5, 0.0, 1.2])
    pts = _cap(centre, 0.04, np.array([0.0, 0.0, 1.2]), 400, 0)
    drive = np.c_[np.zeros(11), np.linspace(-1, 1, 11)]
    cfg = ClusterConfig(eps_m=0.03, min_points=5, min_radius_m=0.02)
    plain = fruit_clusters(pts, cfg, drive)
    moved = fruit_clusters(pts, cfg.model_copy(update={"centre_offset_m": 0.02}), drive)
    assert len(plain.centre) == len(moved.centre) == 1
    assert abs(np.linalg.norm(plain.centre[0] - centre) - 0.02) < 0.004
    assert np.linalg.norm(moved.centre[0] - centre) < 0.004
    # the extent and count do not move with the centre
    assert np.allclose(plain.extent, moved.extent) and (plain.n_points == moved.n_points).all()


def test_two_apples_apart_are_two_clusters_and_a_leaf_sized_blob_is_gated_out():
    a = _cap(np.array([1.5, 0.0, 1.0]), 0.04, np.zeros(3), 60, 1)
    b = _cap(np.array([1.5, 0.3, 1.0]), 0.04, np.zeros(3), 60, 2)
    tiny = np.array([1.5, 0.6, 1.0]) + np.random.default_rng(3).normal(0, 0.002, (20, 3))  # radius ~5 mm
    cl = fruit_clusters(np.vstack([a, b, tiny]), ClusterConfig(eps_m=0.03, min_points=8, min_radius_m=0.02))
    assert len(cl.centre) == 2 and sorted(cl.n_points.tolist()) == [60, 60]
