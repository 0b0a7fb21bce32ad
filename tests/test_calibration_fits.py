"""The calibration's fits on synthetic points with known truth: RANSAC circles of known radius, Kabsch, the
hole layout's identification and the in-plane board fit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stages.calibration.board import BoardSpec
from stages.calibration.circles import ransac_circle
from stages.calibration.holes import fit_layout, match_layout
from stages.calibration.rigid import kabsch


def _ring(rng, centre, radius, n, sigma):
    a = rng.uniform(0, 2 * np.pi, n)
    return np.asarray(centre) + (radius + rng.normal(0, sigma, n))[:, None] * np.column_stack([np.cos(a), np.sin(a)])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ransac_circle_finds_a_known_centre_among_outliers(seed):
    rng = np.random.default_rng(seed)
    centre, r, n, sigma = np.array([0.31, -0.12]), 0.12, 40, 0.004
    ring = _ring(rng, centre, r, n, sigma)
    outliers = rng.uniform(-0.5, 0.5, (30, 2)) + centre  # 43 % of the points
    pts = np.concatenate([ring, outliers])
    fit = ransac_circle(pts, r, tol=3 * sigma, iterations=400, rng=np.random.default_rng(seed))
    assert fit is not None
    # least squares with the radius known: cov(centre) = sigma^2 (sum u u^T)^-1 ~ sigma^2 * 2 / n per axis for
    # directions u spread round the circle; 5 sigma of that per axis, times sqrt(2) for the distance. Outliers that
    # happen to fall in the 3-sigma band (about 30 * area(band) / area(box) ~ 0.6 of a point) are part of that.
    bound = 5 * sigma * np.sqrt(2 / n) * np.sqrt(2)
    assert np.linalg.norm(fit.centre - centre) < bound
    assert fit.inliers[:n].mean() > 0.95  # a 3-sigma band keeps 99.7 % of the ring
    assert fit.inliers[n:].sum() <= 3


def test_ransac_circle_refuses_a_centre_inside_material():
    """Of two rings the one with more points has material at its centre (no hole can be there): the other wins."""
    rng = np.random.default_rng(3)
    r = 0.1
    hole, solid = np.array([0.0, 0.0]), np.array([0.5, 0.0])
    pts = np.concatenate([_ring(rng, hole, r, 12, 0.001), _ring(rng, solid, r, 20, 0.001)])
    material = solid + rng.uniform(-0.03, 0.03, (20, 2))
    assert np.linalg.norm(ransac_circle(pts, r, 0.004, 300, np.random.default_rng(0)).centre - solid) < 0.01
    fit = ransac_circle(pts, r, 0.004, 300, np.random.default_rng(0), forbidden=material)
    assert fit is not None and np.linalg.norm(fit.centre - hole) < 0.01


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_kabsch_recovers_a_random_rotation(seed):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    t = rng.normal(0, 1, 3)
    src = rng.normal(0, 0.5, (12, 3))
    fit = kabsch(src, src @ R.T + t)
    # noise-free: exact up to rounding, about 1e-15 times the condition of the point cloud (spread 0.5 m)
    assert np.abs(fit.R - R).max() < 1e-12 and np.abs(fit.t - t).max() < 1e-12
    assert np.isclose(np.linalg.det(fit.R), 1.0) and fit.rms < 1e-12
    sigma = 0.002
    noisy = kabsch(src, src @ R.T + t + rng.normal(0, sigma, src.shape))
    # rotation error per axis ~ sigma / sqrt(sum of squared distances from that axis); bound the total angle by
    # 5 sigma over the smallest such spread
    q = src - src.mean(axis=0)
    spread = np.sqrt(np.linalg.eigvalsh(sum(np.eye(3) * (x @ x) - np.outer(x, x) for x in q)).min())
    angle = Rotation.from_matrix(noisy.R.T @ R).magnitude()
    assert angle < 5 * np.sqrt(3) * sigma / spread


def test_kabsch_gives_a_rotation_for_mirrored_points():
    """Points mirrored in a plane have no rotation that fits them; the fit is still a rotation (det +1)."""
    rng = np.random.default_rng(5)
    src = rng.normal(0, 1, (10, 3))
    fit = kabsch(src, src * np.array([1.0, 1.0, -1.0]))
    assert np.isclose(np.linalg.det(fit.R), 1.0)


def test_kabsch_in_2d():
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    src = np.random.default_rng(6).normal(0, 1, (5, 2))
    fit = kabsch(src, src @ R.T + [0.3, -0.2])
    assert np.abs(fit.R - R).max() < 1e-12


def test_the_default_layout_identifies_any_three_holes():
    """Every subset of three holes (in any order) maps back to its own board holes, and no other assignment
    fits within 2 cm: the bound ``max_layout_rms_m`` (3 cm) with the holes' centre scatter (a few mm)."""
    layout = np.asarray(BoardSpec().holes_m)
    a = 0.9
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    for drop in range(len(layout)):
        ids = np.array([i for i in range(len(layout)) if i != drop])[::-1]
        found = layout[ids] @ R.T + [1.0, 2.0]
        got, rms, second = match_layout(found, layout)
        assert got.tolist() == ids.tolist() and rms < 1e-9 and second > 0.02


def test_fit_layout_places_the_board_from_edge_samples():
    """Edge samples of three holes of a rotated, shifted board: the joint in-plane fit returns that pose."""
    board = BoardSpec()
    layout = np.asarray(board.holes_m)
    rng = np.random.default_rng(7)
    a, t = 0.4, np.array([0.05, -0.03])
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    ids = [0, 2, 3]
    members = [_ring(rng, layout[i] @ R.T + t, board.hole_radius_m, 8, 0.003) for i in ids]
    start = kabsch(layout[ids], layout[ids] @ R.T + t + 0.01)  # a start 1 cm off
    R2, t2 = fit_layout(members, layout[ids], board.hole_radius_m, start)
    # 24 samples of 3 mm for 3 parameters: ~3 mm * sqrt(2 / 24) ~ 0.9 mm per hole centre; 5 of that
    assert np.abs(layout @ R2.T + t2 - (layout @ R.T + t)).max() < 5 * 0.003 * np.sqrt(2 / 24)
