"""The LiDAR map's loaders, map build, ground removal and occupancy grid on the real Ouster OS1-128 scan
(``../shared/data/orchard_lidar_ouster/orchard.pcd``: one tree row, trunks and canopy, no labels)."""

from __future__ import annotations

import numpy as np
import pytest

from stages.common import ground as gr
from stages.common import lidarmap as lm
from stages.common.occupancy import GroundHeight, occupancy_grid
from tests.conftest import SHARED_DATA, shared_file

PCD = SHARED_DATA / "orchard_lidar_ouster" / "orchard.pcd"
CSF = gr.CsfConfig()


@pytest.fixture(scope="module")
def scan_map():
    xyz = lm.load_pcd(shared_file(PCD))
    return xyz, lm.build_map(lm.single_scan(xyz), 0.02, 20, 2.0)


def test_the_pcd_loads_as_the_readme_describes_it(scan_map):
    xyz, m = scan_map
    # README: 72,748 points cropped to x 0-12 m, y -4.6-4.6 m
    assert len(xyz) == 72_748
    assert xyz[:, 0].min() >= 0 and xyz[:, 0].max() <= 12.0 and np.abs(xyz[:, 1]).max() <= 4.63
    # the voxel grid merges points and the outlier filter drops some, never adds any
    assert 0 < len(m.xyz) <= len(xyz) and m.outliers > 0 and m.n_raw.sum() <= len(xyz)


def test_csf_ground_is_a_smooth_surface_and_agrees_with_the_plane_on_flat_ground(scan_map):
    _, m = scan_map
    csf = gr.csf_ground(m.xyz, CSF)
    plane, _ = gr.plane_ground(m.xyz, 0.15)
    # a row scan from the ground sees ground and trees: both are a real share of the returns
    assert 0.1 < csf.mean() < 0.9
    # ground returns lie within class_threshold of the settled cloth; over a 12 m crop the cloth is near planar,
    # so their RMS distance to one plane stays under that threshold
    assert gr.ground_residual_m(m.xyz, csf) < CSF.class_threshold_m
    # on ground this flat the plane baseline finds the same set (both within 0.15 m of the ground surface)
    assert (csf & plane).sum() / (csf | plane).sum() > 0.8


def test_occupancy_grid_marks_the_tree_row_and_leaves_the_ground_free(scan_map, tmp_path):
    _, m = scan_map
    g = gr.csf_ground(m.xyz, CSF)
    height = GroundHeight.from_ground(m.xyz[g], 0.5, m.xyz[:, :2]).above(m.xyz[~g])
    occ = occupancy_grid(m.xyz[~g], height, 0.1, 0.15, 2.5, 2)
    raster = occ.raster()
    assert raster.shape == (occ.shape[1], occ.shape[0]) and raster.sum() == len(occ.ix) > 0
    # obstacle cells are a minority of a 12 x 9 m grid with one tree row in it
    assert raster.mean() < 0.5
    # every occupied cell holds points between 0.15 and 2.5 m above the local ground
    assert (occ.max_height_m >= 0.15).all() and (occ.max_height_m <= 2.5).all()
