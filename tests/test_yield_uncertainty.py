"""Monte Carlo uncertainty of radius, volume and mass, checked against analytic cases and simulated truth."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.reports.base import report_json
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.config import SizeConfig, UncertaintyConfig
from stages.yieldmap.size import apple_radius, reference_density, sphere_volume
from stages.yieldmap.uncertainty import covariance_factors, draw_volumes, group_intervals
from stages.yieldmap.views import SizeViews
from tests.worlds.yieldmap import make_world

FX = FY = 800.0


def _one_view(n: int, z: float, w: float):
    """n apples, each seen once on the optical axis at depth z with a w x w px box (camera axes = ENU axes)."""
    shape = (n, 1)
    cam = np.zeros(shape + (3,))
    cam[..., 2] = z
    rot = np.broadcast_to(np.eye(3), shape + (3, 3)).copy()
    return SizeViews(np.full(shape, w), np.full(shape, w), cam, rot, np.ones(shape, bool))


def test_depth_uncertainty_propagates_linearly_into_the_radius():
    # one view: r = w z / (2 f), so sd(r) = r sd(z) / z for a landmark with isotropic covariance sigma^2
    z, w, sigma = 2.0, 40.0, 0.05
    views = _one_view(1, z, w)
    cov = np.diag([sigma ** 2] * 3).reshape(1, 9)
    factors, bad = covariance_factors(cov)
    r = apple_radius(views, FX, FY)
    draws = draw_volumes(views, factors, r, FX, FY, 0.0, 4000, seed=1)
    # 4000 draws: the sd estimate has a relative standard error of 1/sqrt(2 * 4000) ~ 1.1 %
    assert bad == 0
    assert np.std(draws.radius_m) == pytest.approx(r[0] * sigma / z, rel=0.05)


def test_box_noise_propagates_into_the_radius():
    # one view, exact depth: r = z (w + h) / (4 f) with independent N(0, s^2) on w and h: sd(r) = z s sqrt(2) / (4 f)
    z, w, s = 2.0, 40.0, 2.0
    views = _one_view(1, z, w)
    factors, _ = covariance_factors(np.zeros((1, 9)))
    draws = draw_volumes(views, factors, apple_radius(views, FX, FY), FX, FY, s, 4000, seed=2)
    assert np.std(draws.radius_m) == pytest.approx(z * s * np.sqrt(2) / (4 * FX), rel=0.05)


def test_without_measurement_noise_the_interval_is_the_density_range():
    w = make_world(rows=2, trees_per_row=3, seed=3)
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef,
                  config=YieldConfig(uncertainty=UncertaintyConfig(box_sigma_px=0.0)))
    s = report_json(y["yield_summary"])["mass_kg"]
    v = report_json(y["yield_summary"])["volume_m3"]
    assert s["interval"] == pytest.approx([650.0 * v, 850.0 * v], rel=1e-9)
    assert s["measurement_interval"] == pytest.approx([s["nominal"], s["nominal"]], rel=1e-9)


def test_independent_apples_shrink_the_relative_interval_of_their_sum():
    # N identical independent apples: the relative spread of the sum is that of one apple / sqrt(N)
    n = 100
    views = _one_view(n, 2.0, 40.0)
    factors, _ = covariance_factors(np.tile(np.diag([0.05 ** 2] * 3).reshape(1, 9), (n, 1)))
    r = apple_radius(views, FX, FY)
    d = draw_volumes(views, factors, r, FX, FY, 0.0, 2000, seed=4)
    vol = sphere_volume(r)
    one = group_intervals(np.array([0] + [-1] * (n - 1)), 1, vol, d.volume_m3, 1.0, 1.0, 1.0, 0.95)
    all_ = group_intervals(np.zeros(n, np.int64), 1, vol, d.volume_m3, 1.0, 1.0, 1.0, 0.95)
    width_one = (one.hi_kg - one.lo_kg)[0] / one.mass_kg[0]
    width_all = (all_.hi_kg - all_.lo_kg)[0] / all_.mass_kg[0]
    # quantiles of 2000 draws: ~5 % sampling error on each width; 20 % leaves room for both
    assert width_all / width_one == pytest.approx(1 / np.sqrt(n), rel=0.2)


def test_radius_sd_and_intervals_match_the_simulated_errors():
    sigma_pos, sigma_box = 0.02, 1.0
    w = make_world(rows=3, trees_per_row=8, seed=8, box_sigma_px=sigma_box, position_sigma_m=sigma_pos,
                   displace=True)
    cfg = YieldConfig(size=SizeConfig(rank_by="depth"), uncertainty=UncertaintyConfig(samples=400))
    y = yield_map(w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef, config=cfg)
    a = y["apples"]
    r = a.column("radius_mm").to_numpy()
    sd = a.column("radius_sd_mm").to_numpy()
    z = (r - 1000 * w.true_radius_m) / sd
    n = len(z)
    # z-scores of a calibrated model have sd 1; with n ~ 290 apples the sample sd is within ~4 % of it, and the
    # estimated box noise and the median-of-15 model add some more: 25 %
    assert np.std(z) == pytest.approx(1.0, rel=0.25)
    rho = reference_density(0.080, 0.200)
    v_true = 4 / 3 * np.pi * w.true_radius_m ** 3
    v_lo = a.column("mass_lo_g").to_numpy() / 1000 / 650.0
    v_hi = a.column("mass_hi_g").to_numpy() / 1000 / 850.0
    cover = np.mean((v_true >= v_lo) & (v_true <= v_hi))
    # nominal 95 %: binomial sd for n apples is sqrt(0.95 * 0.05 / n) ~ 1.3 %; allow 5 sd below, and above
    assert 0.95 - 5 * np.sqrt(0.95 * 0.05 / n) <= cover <= 1.0
    assert report_json(y["yield_summary"])["density_kg_m3"]["nominal"] == pytest.approx(rho)


def test_monte_carlo_is_deterministic_for_a_seed():
    w = make_world(rows=1, trees_per_row=3, seed=9, box_sigma_px=1.0, position_sigma_m=0.01)
    args = (w.landmarks_refined, w.observations, w.poses_refined, w.camera, w.georef)
    a = yield_map(*args, config=YieldConfig())["apples"]
    b = yield_map(*args, config=YieldConfig())["apples"]
    c = yield_map(*args, config=YieldConfig(uncertainty=UncertaintyConfig(seed=1)))["apples"]
    assert a.equals(b)
    assert not np.array_equal(a.column("mass_hi_g").to_numpy(), c.column("mass_hi_g").to_numpy())
    np.testing.assert_array_equal(a.column("mass_g").to_numpy(), c.column("mass_g").to_numpy())
