"""The canopy volume's voxel count against worlds whose occupied cubes are known by construction."""

from __future__ import annotations

import numpy as np

from stages.semantic.canopy import occupied_voxels


def test_points_in_known_cubes_count_each_cube_once():
    rng = np.random.default_rng(3)
    voxel = 0.1
    cubes = rng.choice(20 * 30 * 40, size=500, replace=False)
    idx = np.stack(np.unravel_index(cubes, (20, 30, 40)), 1) - np.array([7, 11, 3])  # negative cells too
    # 1 to 5 points strictly inside each chosen cube
    reps = rng.integers(1, 6, len(idx))
    cells = np.repeat(idx, reps, 0)
    xyz = (cells + rng.uniform(0.05, 0.95, cells.shape)) * voxel
    assert occupied_voxels(xyz, voxel) == 500
    assert occupied_voxels(xyz, voxel) == len(np.unique(np.floor(xyz / voxel).astype(np.int64), axis=0))


def test_one_point_is_one_cube_and_a_far_pair_is_two():
    assert occupied_voxels(np.array([[1.23, -4.56, 7.89]]), 0.2) == 1
    assert occupied_voxels(np.array([[0.01, 0.01, 0.01], [90.01, -80.01, 30.01]]), 0.05) == 2
