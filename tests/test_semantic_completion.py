"""The semantic map's completion (height-band prior, trunk zone) and the exact interior skip of the KNN
smoothing, on small worlds with known labels."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.semantic import UNLABELLED, MapClass
from stages.semantic.completion import complete, height_prior
from stages.semantic.config import CompletionConfig
from stages.semantic.consistency import N_CLASSES, interior, knn_smooth


def test_an_unseen_point_takes_the_most_common_label_of_its_height_band():
    # band 0.6-0.8 m: 60 wood, 40 leaf labelled; band 1.6-1.8 m: 100 leaf; one unseen point in each
    h = np.r_[np.full(100, 0.7), np.full(100, 1.7), 0.7, 1.7]
    lab = np.r_[[MapClass.WOOD] * 60 + [MapClass.LEAF] * 40, [MapClass.LEAF] * 100, UNLABELLED, UNLABELLED]
    out = height_prior(lab.astype(np.int8), h, 0.2, 50)
    assert out[-2] == MapClass.WOOD and out[-1] == MapClass.LEAF
    assert (out[:-2] == lab[:-2]).all()  # labelled points keep their label


def test_a_band_with_too_few_labelled_points_uses_the_whole_maps_prior():
    # 3 wood points at 2.5 m (under min_points = 50), 100 leaf at 1 m: the unseen point at 2.5 m is leaf
    h = np.r_[np.full(3, 2.5), np.full(100, 1.0), 2.5]
    lab = np.r_[[MapClass.WOOD] * 3, [MapClass.LEAF] * 100, UNLABELLED].astype(np.int8)
    assert height_prior(lab, h, 0.2, 50)[-1] == MapClass.LEAF


def test_the_trunk_zone_makes_low_points_wood_except_fruit():
    h = np.array([0.2, 0.3, 0.4, 1.5, 1.5])
    lab = np.array([MapClass.LEAF, MapClass.FRUIT, UNLABELLED, MapClass.LEAF, UNLABELLED], np.int8)
    out = complete(lab, h, CompletionConfig(enabled=True, trunk_height_m=0.5, min_band_points=1))
    assert out.tolist() == [MapClass.WOOD, MapClass.FRUIT, MapClass.WOOD, MapClass.LEAF, MapClass.LEAF]
    # without a trunk zone the camera's leaf at 0.2 m stays
    assert complete(lab, h, CompletionConfig(enabled=True, min_band_points=1))[0] == MapClass.LEAF


def _reference_smooth(xyz, labels, k, majority):
    """Eq. 14 by brute force: every point's k nearest others, by full distance sort."""
    d = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = np.argsort(d, axis=1, kind="stable")[:, :k]
    nl = labels[nn]
    counts = np.stack([(nl == c).sum(1) for c in range(N_CLASSES)], 1)
    change = (nl != labels[:, None]).any(1) & (counts.max(1) / k > majority)
    return np.where(change, counts.argmax(1), labels).astype(np.int8)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_the_interior_skip_gives_the_labels_of_a_full_search(seed):
    # dense blobs of one label each (interior points exist) with a mixed seam and a few unlabelled points;
    # continuous random coordinates make distance ties (which order neighbours arbitrarily) of probability 0
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 0.6, (4, 3))
    xyz = np.vstack([c + rng.normal(0, 0.04, (150, 3)) for c in centres])
    labels = np.repeat(rng.integers(-1, 4, 4), 150).astype(np.int8)
    labels[rng.random(len(labels)) < 0.05] = rng.integers(-1, 4)
    want = _reference_smooth(xyz, labels, 10, 0.6)
    assert (knn_smooth(xyz, labels, 10, 0.6) == want).all()


def test_interior_points_are_found_in_a_dense_block_of_one_label():
    # a 0.9 m cube of points 3 cm apart, one label: its core is interior; a different label at one corner
    # (cube 0 of 0.15 m) makes the points whose 5 x 5 x 5 cubes reach cube 0 not interior, while those in
    # cube 5 (x, y, z >= 0.75 m; their cubes 3-7 do not reach it) stay interior
    g = np.arange(30) * 0.03
    xyz = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    labels = np.full(len(xyz), MapClass.LEAF, np.int8)
    core = (np.abs(xyz - 0.45) < 0.1).all(1)
    assert interior(xyz, labels, 10)[core].all()
    labels[np.linalg.norm(xyz, axis=1) < 0.05] = MapClass.WOOD
    inner = interior(xyz, labels, 10)
    assert not inner[np.linalg.norm(xyz, axis=1) < 0.3].any()
    assert inner[(xyz >= 0.75).all(1)].all()


def test_the_ground_band_takes_back_what_the_cloth_bridged():
    # a furrow point 5 cm below and one 8 cm above the local ground: ground; a trunk point at 0.3 m: wood
    h = np.array([-0.05, 0.08, 0.3])
    lab = np.array([UNLABELLED, MapClass.LEAF, MapClass.LEAF], np.int8)
    out = complete(lab, h, CompletionConfig(enabled=True, trunk_height_m=0.5, ground_height_m=0.1,
                                            min_band_points=1))
    assert out.tolist() == [MapClass.GROUND, MapClass.GROUND, MapClass.WOOD]


def test_the_leader_zone_makes_points_over_a_trunk_wood_at_any_height():
    # points 2 cm and 10 cm from a trunk axis, at 1.5 m; a fruit 2 cm from it keeps its label
    h = np.array([1.5, 1.5, 1.5])
    lab = np.array([MapClass.LEAF, MapClass.LEAF, MapClass.FRUIT], np.int8)
    cfg = CompletionConfig(enabled=True, leader_radius_m=0.05, min_band_points=1)
    out = complete(lab, h, cfg, np.array([0.02, 0.10, 0.02]))
    assert out.tolist() == [MapClass.WOOD, MapClass.LEAF, MapClass.FRUIT]
    # without trunk distances (no trees found) the zone is skipped
    assert complete(lab, h, cfg)[0] == MapClass.LEAF
