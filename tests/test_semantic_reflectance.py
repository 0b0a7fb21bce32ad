"""The LiDAR intensity's class bands (stages/semantic/reflectance.py) on points with known labels."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from schemas.semantic import MapClass
from stages.semantic.config import ReflectanceConfig
from stages.semantic.reflectance import apply_bands, representative_intensity

W, L, F, G = (int(c) for c in (MapClass.WOOD, MapClass.LEAF, MapClass.FRUIT, MapClass.GROUND))
BANDS = ReflectanceConfig(enabled=True, wood=(0, 96), leaf=(96, 1000), fruit=(77, 128), ground=(0, 72),
                          ground_max_height_m=0.3)


def test_a_label_outside_its_band_takes_the_most_common_class_allowed_there():
    # intensities and the classes they allow: 50 wood; 90 wood or fruit; 110 leaf or fruit; 150 leaf
    lab = np.array([L, L, W, F, F, L, L, L, W, W], np.int8)  # leaf most common, then wood
    inten = np.array([50, 90, 110, 150, 110, 110, 150, 150, 90, 50], np.float32)
    out = apply_bands(lab, inten, np.ones(len(lab)), BANDS)
    # leaf at 50 -> wood (the only class there); leaf at 90 -> wood (wood and fruit allowed, wood more common);
    # wood at 110 -> leaf (leaf and fruit, leaf more common); fruit at 150 -> leaf; labels inside their band stay
    assert out.tolist() == [W, W, L, L, F, L, L, L, W, W]


def test_ground_points_and_points_outside_every_band_keep_their_label():
    bands = BANDS.model_copy(update={"leaf": (100, 1000)})  # 96-100: fruit only; NaN: no band
    lab = np.array([G, L, W], np.int8)
    out = apply_bands(lab, np.array([150, np.nan, 2000], np.float32), np.ones(3), bands)
    assert out.tolist() == [G, L, W]


def test_low_wood_in_the_soil_band_is_ground():
    # wood at 0.1 m in the soil band -> ground; at 0.5 m, or brighter than the band, it stays wood
    lab = np.array([W, W, W], np.int8)
    out = apply_bands(lab, np.array([60, 60, 80], np.float32), np.array([0.1, 0.5, 0.1]), BANDS)
    assert out.tolist() == [G, W, W]


def test_the_representative_return_reads_its_own_scan_and_index():
    # two scans (ids 7 and 3, stored in that order) of 3 and 2 returns; the map points name (scan, index)
    scan_id = np.array([7, 7, 7, 3, 3])
    inten = np.array([10, 11, 12, 30, 31], np.float32)
    got = representative_intensity(scan_id, inten, np.array([3, 7, 7]), np.array([1, 0, 2]))
    assert got.tolist() == [31, 10, 12]


def test_a_fixed_preference_does_not_flip_with_the_label_counts():
    # fruit outnumbers wood among the labels, so the map's order would send a leaf point at 90 (wood or fruit
    # allowed) to fruit; with prefer (wood, leaf, fruit) it is wood, and a wood point at 110 (leaf or fruit) is leaf
    lab = np.array([F, F, F, F, W, L, L, L, L, L, L, W], np.int8)
    inten = np.array([110, 110, 110, 110, 50, 150, 150, 150, 150, 150, 90, 110], np.float32)
    by_count = apply_bands(lab, inten, np.ones(len(lab)), BANDS)
    fixed = apply_bands(lab, inten, np.ones(len(lab)), BANDS.model_copy(update={"prefer": ("wood", "leaf", "fruit")}))
    assert by_count[10] == F and fixed[10] == W
    assert by_count[11] == fixed[11] == L
    assert fixed[:10].tolist() == lab[:10].tolist()  # inside their bands: unchanged


def test_a_class_named_twice_in_prefer_is_refused():
    with pytest.raises(ValidationError, match="twice"):
        ReflectanceConfig(prefer=("wood", "wood"))
