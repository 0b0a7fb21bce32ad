"""Property tests: geodetic <-> ENU round trips and alignment recovering known transforms."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stages.common.frames import enu_to_geodetic, geodetic_to_enu, utm_epsg
from stages.georef.align import align, kabsch

lat = st.floats(-80.0, 80.0)
lon = st.floats(-179.9, 179.9)
alt = st.floats(-100.0, 3000.0)
offset = st.floats(-5000.0, 5000.0)


@settings(max_examples=200, deadline=None)
@given(lat, lon, alt, offset, offset, st.floats(-200.0, 200.0))
def test_enu_geodetic_round_trip_sub_millimetre(lat0, lon0, h0, e, n, u):
    origin = (lat0, lon0, h0)
    llh = enu_to_geodetic(np.array([[e, n, u]]), origin)
    back = geodetic_to_enu(llh[:, 0], llh[:, 1], llh[:, 2], origin)
    assert np.linalg.norm(back[0] - [e, n, u]) < 1e-3


@settings(max_examples=100, deadline=None)
@given(lat, lon, alt)
def test_origin_maps_to_zero(lat0, lon0, h0):
    enu = geodetic_to_enu([lat0], [lon0], [h0], (lat0, lon0, h0))
    assert np.abs(enu).max() < 1e-6


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _trajectory(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    # a lawn-mower path with some height variation: non-degenerate in all three axes
    s = np.linspace(0, 4 * np.pi, n)
    return np.stack([20 * np.cos(s) + 3 * s, 15 * np.sin(2 * s), 2 * np.sin(3 * s)], 1) + rng.normal(0, 0.01, (n, 3))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-np.pi, np.pi), st.floats(0.0, 1.0))
def test_alignment_recovers_random_rigid_transform(seed, angle, tilt):
    rng = np.random.default_rng(seed)
    axis = np.array([tilt * rng.normal(), tilt * rng.normal(), 1.0])
    R = _rot(axis, angle)
    t = rng.uniform(-1000, 1000, 3)
    traj = _trajectory(rng)
    gnss = traj @ R.T + t
    sim, inl = align(traj, gnss, with_scale=False, yaw_only=False, min_disp=1.0, mad_k=4.0)
    assert np.allclose(sim.R, R, atol=1e-6)
    assert np.allclose(sim.t, t, atol=1e-4)
    assert inl.all()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-np.pi, np.pi), st.floats(0.5, 2.0))
def test_alignment_recovers_yaw_and_scale_despite_outliers(seed, yaw, scale):
    rng = np.random.default_rng(seed)
    R = _rot(np.array([0.0, 0.0, 1.0]), yaw)
    t = rng.uniform(-100, 100, 3)
    traj = _trajectory(rng)
    gnss = scale * traj @ R.T + t + rng.normal(0, 0.02, traj.shape)
    bad = rng.choice(len(gnss), 15, replace=False)
    gnss[bad] += rng.normal(0, 1, (15, 3)) * 5.0 + 8.0  # multipath-like jumps of metres
    sim, inl = align(traj, gnss, with_scale=True, yaw_only=True, min_disp=1.0, mad_k=4.0)
    # each displacement pair (>= 1 m apart) sees heading noise of about sigma * sqrt(2) / 1 m; the fit
    # averages ~N of them, so its standard error is sigma * sqrt(2) / sqrt(N); allow five of those
    sigma_rad = 0.02 * np.sqrt(2) / 1.0 / np.sqrt(inl.sum())
    yaw_err = np.arctan2(sim.R[1, 0], sim.R[0, 0]) - yaw
    assert abs((yaw_err + np.pi) % (2 * np.pi) - np.pi) < 5 * sigma_rad
    assert abs(sim.scale - scale) < 5 * sigma_rad * scale
    assert not inl[bad].any()
    assert inl.sum() >= len(gnss) - len(bad) - 2


def test_kabsch_of_reflection_is_a_rotation():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 3))
    b = a * np.array([1, 1, -1])  # a mirror image has no rotation: the fit must stay proper
    R, _ = kabsch(a, b, with_scale=False, yaw_only=False)
    assert np.isclose(np.linalg.det(R), 1.0)


def test_utm_zone_of_the_paper_site_and_hemispheres():
    # Vacaria, Brazil: lon -50.88 -> zone floor((-50.88 + 180) / 6) + 1 = 22, southern hemisphere
    assert utm_epsg(-28.51, -50.88) == 32722
    assert utm_epsg(42.37, -71.15) == 32619
    # Norway exception: zone 32V is widened west to 3 E, so Bergen (60.39 N, 5.32 E) is in zone 32, not 31
    assert utm_epsg(60.39, 5.32) == 32632
