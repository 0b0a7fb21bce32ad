"""Radius, volume and mass from boxes and depths (paper eqs. 32-39) on worlds with known apples."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.types import Intrinsics
from stages.yieldmap.size import apple_radius, box_sigma, masked_median, reference_density, sphere_volume
from stages.yieldmap.views import size_views
from tests.worlds.yieldmap import make_world


def _views(w, **kw):
    lm = w.landmarks_refined
    xyz = np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    args = dict(top=15, inliers_only=True, min_depth_m=0.05)
    args.update(kw)
    return size_views(lm.column("track_id").to_numpy(), xyz, w.observations, w.poses_refined, **args)


def test_reference_density_is_the_paper_value_from_its_definition():
    # rho = m / (pi d^3 / 6) for the 8.0 cm, 200 g reference fruit; the paper rounds it to 746 kg/m^3
    rho = reference_density(0.080, 0.200)
    assert rho == pytest.approx(0.200 / (math.pi * 0.080 ** 3 / 6.0), rel=1e-12)
    assert round(rho) == 746


def test_exact_boxes_recover_every_radius_and_mass():
    w = make_world(rows=2, trees_per_row=4, seed=2)
    intr = Intrinsics.from_camera_table(w.camera)
    v = _views(w)
    r = apple_radius(v, intr.fx, intr.fy)
    # boxes are stored as float32 (relative rounding 2^-24 ~ 6e-8); the radius is linear in them, the mass cubic
    np.testing.assert_allclose(r, w.true_radius_m, rtol=2e-7)
    rho = reference_density(0.080, 0.200)
    np.testing.assert_allclose(rho * sphere_volume(r), rho * 4 / 3 * np.pi * w.true_radius_m ** 3, rtol=6e-7)


def test_size_views_keep_the_largest_boxes_in_front_of_the_camera():
    w = make_world(rows=1, trees_per_row=2, seed=4)
    v = _views(w, top=5)
    assert v.valid.sum(axis=1).max() == 5 and (v.depth_m[v.valid] > 0).all()
    area = v.w_px * v.h_px
    # every kept view is at least as large as every observation of that apple that was left out
    obs = w.observations
    tid = obs.column("track_id").to_numpy()
    all_area = obs.column("w_px").to_numpy() * obs.column("h_px").to_numpy()
    for k, t in enumerate(w.landmarks_refined.column("track_id").to_numpy()):
        kept = np.sort(area[k][v.valid[k]])
        others = np.sort(all_area[tid == t])[::-1][5:]
        assert len(others) == 0 or kept.min() >= others.max() - 1e-3


def test_rank_by_depth_picks_the_closest_views():
    w = make_world(rows=1, trees_per_row=2, seed=4, box_sigma_px=2.0)
    by_depth = _views(w, top=5, rank_by="depth")
    by_box = _views(w, top=5, rank_by="box")
    assert (by_depth.depth_m[by_depth.valid].max() <= by_box.depth_m[by_box.valid].max() + 1e-12)


def test_outlier_views_and_views_without_a_pose_are_not_used():
    w = make_world(rows=1, trees_per_row=2, seed=6)
    obs = w.observations
    n = obs.num_rows
    # mark every second observation as a RANSAC outlier; drop the poses of the first 50 frames
    inlier = np.arange(n) % 2 == 0
    obs2 = obs.set_column(obs.schema.get_field_index("inlier"), "inlier", pa.array(inlier))
    poses = w.poses_refined.filter(pa.array(w.poses_refined.column("frame_id").to_numpy() >= 50))
    lm = w.landmarks_refined
    xyz = np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    v = size_views(lm.column("track_id").to_numpy(), xyz, obs2, poses, top=1000, inliers_only=True, min_depth_m=0.05)
    usable = inlier & (obs.column("frame_id").to_numpy() >= 50)
    assert v.valid.sum() == usable.sum()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0.01, 1.0), min_size=0, max_size=15), min_size=1, max_size=20))
def test_masked_median_equals_numpy_median_of_the_valid_entries(rows):
    width = 15
    vals = np.zeros((len(rows), width))
    valid = np.zeros((len(rows), width), bool)
    for i, r in enumerate(rows):
        vals[i, :len(r)] = r
        valid[i, :len(r)] = True
    got = masked_median(vals, valid)
    want = np.array([np.median(r) if r else np.nan for r in rows])
    np.testing.assert_allclose(got, want, rtol=1e-12, equal_nan=True)


def test_box_sigma_estimates_the_simulated_box_noise():
    sigma = 1.5
    w = make_world(rows=3, trees_per_row=8, seed=7, box_sigma_px=sigma)
    intr = Intrinsics.from_camera_table(w.camera)
    v = _views(w, rank_by="depth")
    est = box_sigma(v, apple_radius(v, intr.fx, intr.fy), intr.fx, intr.fy)
    # ~7000 residuals: the MAD estimate's relative standard error is ~1.1/sqrt(n) ~ 1.3 %; the radius fit on the
    # same 15 views and the w/h pooling leave a few percent of bias: 10 % covers both
    assert est == pytest.approx(sigma, rel=0.10)


@settings(max_examples=100)
@given(st.floats(0.02, 0.06), st.floats(-3.0, 3.0), st.floats(-2.0, 2.0), st.floats(0.5, 5.0))
def test_exact_silhouette_inverts_to_the_radius_anywhere_in_view(r, x, y, z):
    from stages.yieldmap.size import radius_from_extent, silhouette_extent

    f = 600.0
    w = silhouette_extent(r, x, z, f)
    h = silhouette_extent(r, y, z, f)
    assert radius_from_extent(w, x, z, f) == pytest.approx(r, rel=1e-9)
    assert radius_from_extent(h, y, z, f) == pytest.approx(r, rel=1e-9)


def test_paper_model_oversizes_off_axis_fruit_by_the_silhouette_stretch():
    from stages.yieldmap.size import silhouette_extent, view_radius

    f, r, z = 600.0, 0.04, 2.0
    for deg in (0.0, 20.0, 45.0):
        x = z * np.tan(np.radians(deg))
        cam = np.array([x, 0.0, z])
        w = silhouette_extent(r, x, z, f)
        h = silhouette_extent(r, 0.0, z, f)
        assert view_radius(w, h, cam, f, f, "perspective") == pytest.approx(r, rel=1e-9)
        # eq. 32-33 reads the stretched width as a bigger fruit: D_x grows by sqrt(x^2 + z^2) / z = 1 / cos
        paper = view_radius(w, h, cam, f, f, "paper")
        stretch = 1.0 / np.cos(np.radians(deg))
        expected = 0.5 * (r * stretch + r) * np.sqrt(z * z / (z * z - r * r))  # on-axis sqrt term, both axes
        assert paper == pytest.approx(expected, rel=2 * (r / z) ** 2)
