"""Size grades, size outliers, yield zones, crop load and the unclipped Monte Carlo interval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import GradesConfig, ZonesConfig
from stages.yieldmap.cropload import crop_load, tcsa_cm2
from stages.yieldmap.grades import Grades, size_grades_table
from stages.yieldmap.plausibility import outliers
from stages.yieldmap.uncertainty import group_intervals
from stages.yieldmap.zones import classify, jenks_breaks
from tests.worlds.yieldmap import make_world


def test_grade_labels_bounds_and_the_edge_rule():
    g = Grades((65.0, 70.0, 75.0, 80.0))
    assert g.labels == ["<65", "65-70", "70-75", "75-80", ">80"]
    lo, hi = g.bounds_mm
    assert lo == [None, 65.0, 70.0, 75.0, 80.0] and hi == [65.0, 70.0, 75.0, 80.0, None]
    # a diameter on an edge passes the ring: it goes to the grade above
    assert g.label(np.array([64.99, 65.0, 72.5, 80.0, 120.0])) == ["<65", "65-70", "70-75", ">80", ">80"]
    with pytest.raises(ValueError, match="ascending"):
        GradesConfig(edges_mm=(70.0, 65.0))


def test_size_grades_table_counts_and_masses_add_up_per_row_and_block():
    g = Grades((65.0, 75.0))
    d = np.array([60.0, 66.0, 70.0, 80.0, 90.0, 74.9])
    m = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    row = np.array([0, 0, 1, 1, -1, 1])  # the fifth apple is in no row, row index 2 has none
    t = size_grades_table(g, d, m, row, np.array([3, 5, 7], np.int32)).to_pylist()
    block = [r for r in t if r["scope"] == "block"]
    assert [(r["grade"], r["count"]) for r in block] == [("<65", 1), ("65-75", 3), (">75", 2)]
    assert sum(r["mass_kg"] for r in block) == pytest.approx(m.sum())
    rows = [r for r in t if r["scope"] == "row"]
    assert len(rows) == 9  # every grade of every row, empty ones included
    by = {(r["row_id"], r["grade"]): (r["count"], r["mass_kg"]) for r in rows}
    assert by[(3, "<65")] == (1, 0.1) and by[(5, "65-75")] == (2, pytest.approx(0.9)) and by[(7, ">75")] == (0, 0)


def test_an_apple_measured_twice_too_large_is_a_size_outlier_and_a_normal_tail_is_not():
    rng = np.random.default_rng(71)
    r = rng.normal(0.040, 0.0035, 2000)
    r[0] = 0.080  # a box merged over two fruit: ln-shift ln 2 = 0.69 in ln r, ~8 sd of ln r (0.0875)
    z, bad = outliers(r, 5.0)
    assert bad[0] and z[0] > 7
    # 2000 normal radii of CV 9 %: the expected count beyond 5 robust sd is < 0.2, so none is flagged
    assert bad[1:].sum() == 0
    assert not outliers(r, None)[1].any()


def test_the_stage_imputes_size_outliers_and_counts_them():
    w = make_world(rows=2, trees_per_row=5, seed=72)
    base = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=YieldConfig())
    a = base["apples"]
    assert (np.asarray(a.column("diameter_mm").to_numpy()) == pytest.approx(2 * a.column("radius_mm").to_numpy()))
    # a size limit tight enough to catch the world's own spread flags the tails and imputes them
    tight = YieldConfig.model_validate({"plausibility": {"max_robust_z": 1.5}})
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=tight)
    src = np.array(y["apples"].column("radius_source").to_pylist())
    z = y["apples"].column("size_z").to_numpy(zero_copy_only=False).astype(float)
    assert (src == "outlier").sum() == (np.abs(z) > 1.5).sum() > 0
    assert y["yield_summary"].count_size_outliers == (src == "outlier").sum()
    med = np.median(base["apples"].column("radius_mm").to_numpy())
    np.testing.assert_allclose(y["apples"].column("radius_mm").to_numpy()[src == "outlier"], med, rtol=0.05)


def test_jenks_finds_the_natural_groups_and_quantiles_split_by_count():
    v = np.concatenate([np.full(10, 1.0), np.full(3, 5.0), np.full(6, 9.0)]) + np.linspace(0, 0.1, 19)
    assert jenks_breaks(v, 3) == pytest.approx([5.0 + 10 / 18 * 0.1, 9.0 + 13 / 18 * 0.1])
    zones = classify(v, np.ones(len(v), bool), "jenks")
    assert zones == ["low"] * 10 + ["medium"] * 3 + ["high"] * 6
    q = classify(np.arange(9.0), np.ones(9, bool), "quantiles")
    assert q == ["low"] * 3 + ["medium"] * 3 + ["high"] * 3
    # empty cells are no zone
    assert classify(np.array([0.0, 2.0, 3.0]), np.array([False, True, True]), "quantiles")[0] is None


def test_grid_zones_cover_the_cells_with_fruit():
    w = make_world(rows=2, trees_per_row=6, seed=73)
    for method in ("quantiles", "jenks"):
        y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef,
                      config=YieldConfig(zones=ZonesConfig(method=method)))
        g = y["grid"]
        zone = np.array(g.column("zone").to_pylist(), dtype=object)
        fruit = g.column("count").to_numpy() > 0
        assert (zone[~fruit] == None).all() and set(zone[fruit]) == {"low", "medium", "high"}  # noqa: E711
        kg = g.column("kg_per_m2").to_numpy()
        assert kg[zone == "low"].max() < kg[zone == "medium"].min() <= kg[zone == "medium"].max() < \
            kg[zone == "high"].min()
        s = y["yield_summary"].zones
        assert sum(s.cells.values()) == fruit.sum() and s.method == method


def test_tcsa_and_crop_load():
    # a 50 mm trunk: pi (5 cm)^2 / 4 = 19.63 cm^2; 39.27 apples on it are 2 per cm^2
    assert tcsa_cm2(np.array([50.0]))[0] == pytest.approx(math.pi * 25 / 4)
    np.testing.assert_allclose(crop_load(np.array([39.27, 5]), tcsa_cm2(np.array([50.0, np.nan]))),
                               [39.27 / (math.pi * 25 / 4), np.nan])
    assert np.isnan(tcsa_cm2(np.array([0.0]))[0])


def test_the_interval_is_the_monte_carlo_quantiles_even_when_the_nominal_lies_outside():
    # the model's draws all exceed the nominal volume (the nominal radius is biased low): the interval stays
    # where the draws are, and the nominal falls below it
    v_nom = np.array([1.0e-4, 2.0e-4])
    draws = np.stack([np.linspace(1.2e-4, 1.4e-4, 200), np.linspace(2.0e-4, 2.4e-4, 200)])
    iv = group_intervals(np.array([0, 0]), 1, v_nom, draws, 750.0, 650.0, 850.0, 0.95)
    total = draws.sum(axis=0)
    lo, hi = np.quantile(total, [0.025, 0.975])
    assert iv.measurement_lo_kg[0] == pytest.approx(750.0 * lo) and iv.measurement_hi_kg[0] == pytest.approx(750 * hi)
    assert iv.mass_kg[0] < iv.measurement_lo_kg[0]
    assert iv.lo_kg[0] == pytest.approx(650.0 * lo) and iv.hi_kg[0] == pytest.approx(850.0 * hi)


def test_the_robust_cv_of_sizes_is_the_lognormal_sigma():
    from stages.yieldmap.plausibility import robust_cv

    rng = np.random.default_rng(74)
    # ln r ~ N(ln 0.04, 0.09^2): the MAD-based sd of 20000 draws has a relative sd of ~1.17 / sqrt(20000) ~ 0.8 %
    r = 0.04 * np.exp(rng.normal(0.0, 0.09, 20000))
    assert robust_cv(r) == pytest.approx(0.09, rel=0.04)
    assert robust_cv(np.array([np.nan])) is None


def test_noise_corrected_grades_recover_the_true_distribution_from_noisy_sizes():
    from stages.yieldmap.grades import noise_corrected_counts

    rng = np.random.default_rng(75)
    n, tau, noise = 20000, 0.09, 0.25
    true_d = 78.0 * np.exp(rng.normal(0.0, tau, n))
    meas_d = true_d * np.exp(rng.normal(0.0, noise, n))
    g = Grades((65.0, 70.0, 75.0, 80.0))
    truth = np.bincount(g.index(true_d), minlength=5)
    measured = np.bincount(g.index(meas_d), minlength=5)
    corrected = noise_corrected_counts(g, meas_d, np.ones(n, bool), tau)
    assert corrected.sum() == pytest.approx(n)
    # the measured grades are far off (the spread is 2.9x the fruit's); the corrected ones are within sampling
    # error: the robust spread of 20000 draws is known to ~0.8 %, which moves a grade's expected share by well
    # under 1 % of n, plus binomial noise sqrt(n p (1 - p)) <= 71; 2 % of n (400) bounds both
    assert np.abs(measured - truth).max() > 2000
    assert np.abs(corrected - truth).max() < 0.02 * n
    # an apple without its own measurement follows the prior
    one = noise_corrected_counts(g, np.array([78.0, 78.0, 78.0]), np.array([True, True, False]), tau)
    assert one.sum() == pytest.approx(3.0)
