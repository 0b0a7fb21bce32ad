"""DBSCAN and statistical outlier removal: the same answer on every run, checked against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from stages.common.dbscan import dbscan
from stages.common.lidarmap import LidarMap, remove_outliers


def _brute_dbscan(p: np.ndarray, eps: float, min_points: int) -> np.ndarray:
    """The documented rules, on the full distance matrix: core components numbered by lowest index, borders
    to their lowest-index core neighbour."""
    near = np.linalg.norm(p[:, None] - p[None], axis=2) <= eps
    core = near.sum(1) >= min_points
    lab = np.full(len(p), -1)
    nxt = 0
    for i in range(len(p)):
        if not core[i] or lab[i] >= 0:
            continue
        stack = [i]
        lab[i] = nxt
        while stack:
            j = stack.pop()
            for k in np.flatnonzero(near[j] & core & (lab < 0)):
                lab[k] = nxt
                stack.append(k)
        nxt += 1
    for i in np.flatnonzero(~core):
        c = np.flatnonzero(near[i] & core)
        if len(c):
            lab[i] = lab[c[0]]
    return lab


def test_a_border_point_joins_its_lowest_index_core_neighbour():
    """Two clusters on a line (eps 1, min 4) share the border point 1.8: it goes to the cluster listed first."""
    a, border, b = [0.0, 0.3, 0.6, 0.9], [1.8], [2.7, 3.0, 3.3, 3.6]
    first_a = np.array(a + border + b)[:, None]
    assert dbscan(first_a, 1.0, 4).tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1]
    first_b = np.array(b + border + a)[:, None]
    assert dbscan(first_b, 1.0, 4).tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1]


def test_isolated_points_are_noise_and_empty_input_is_empty():
    p = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    assert dbscan(p, 1.0, 2).tolist() == [-1, -1, -1]
    assert dbscan(np.zeros((0, 3)), 1.0, 2).tolist() == []


@pytest.mark.parametrize("seed", range(5))
def test_labels_equal_brute_force_on_random_clouds(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 3, (4, 3))
    p = np.r_[np.concatenate([c + rng.normal(0, 0.12, (40, 3)) for c in centres]), rng.uniform(0, 3, (30, 3))]
    p = p[rng.permutation(len(p))]
    assert (dbscan(p, 0.2, 5) == _brute_dbscan(p, 0.2, 5)).all()


def test_core_partition_does_not_depend_on_point_order():
    """Reordering the points renumbers the clusters but never moves a core point to another cluster."""
    rng = np.random.default_rng(7)
    p = np.concatenate([c + rng.normal(0, 0.1, (50, 2)) for c in ((0, 0), (1, 0), (0, 1))])
    perm = rng.permutation(len(p))
    a, b = dbscan(p, 0.15, 6), dbscan(p[perm], 0.15, 6)[np.argsort(perm)]
    core = np.linalg.norm(p[:, None] - p[None], axis=2).__le__(0.15).sum(1) >= 6
    pairs = {(x, y) for x, y in zip(a[core], b[core], strict=True)}
    assert len(pairs) == len(set(a[core])) == len(set(b[core]))


def test_outlier_removal_drops_far_points_by_the_mean_plus_k_sigma_rule():
    """A dense 20 x 20 x 5 grid of 0.1 m and four points metres away: only those four go, as the rule says."""
    g = np.stack(np.meshgrid(np.arange(20), np.arange(20), np.arange(5), indexing="ij"), -1).reshape(-1, 3) * 0.1
    far = np.array([[5.0, 5, 5], [-5, 0, 0], [0, 9, 0], [8, -8, 3]])
    xyz = np.r_[g, far]
    z = np.zeros(len(xyz), np.int64)
    out = remove_outliers(LidarMap(xyz, z + 1, z, np.arange(len(xyz)), len(xyz), 0), 8, 2.0)
    d = np.sort(np.linalg.norm(xyz[:, None] - xyz[None], axis=2), 1)[:, :8].mean(1)
    expect = d < d.mean() + 2.0 * d.std(ddof=1)
    assert out.outliers == 4 and not expect[-4:].any()
    assert np.array_equal(out.point_index, np.flatnonzero(expect))
