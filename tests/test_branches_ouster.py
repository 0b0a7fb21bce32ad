"""The branches stage on the real Ouster OS1-128 row scan (``../shared/data/orchard_lidar_ouster/orchard.pcd``: one
tree row with trunks and canopy, no labels, no poses): it runs, finds the trunks as upright capsules, and
draws them (``python -m bench.branches --no-speed --ouster /tmp/branches_ouster.png`` prints the counts)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.branches import capsule_figure, ouster_run
from stages.branches import BranchesConfig
from stages.branches.evaluate import capsule_arrays
from tests.conftest import SHARED_DATA, shared_file

PCD = SHARED_DATA / "orchard_lidar_ouster" / "orchard.pcd"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return ouster_run(shared_file(PCD), tmp_path_factory.mktemp("ouster"))


def test_the_real_scan_gives_capsules_and_the_trunks_stand_upright(run):
    out, xyz, ground = run
    s, e, r, d = capsule_arrays(out["branch_capsules"])
    rep = out["branches_report"]
    assert rep["skipped"] is None and rep["capsules"] == len(r) > 0
    assert (r >= 0).all() and (r <= BranchesConfig().capsules.max_radius_m).all()
    # hazards are the capsules whose clearance is below the threshold (0 m by default)
    assert rep["hazards"] == int((d < 0).sum())
    # the row's trunks: upright capsules (axis within 25 degrees of vertical) in the lowest metre above the
    # ground, which below the canopy holds little else that is line-like
    u = (e - s) / np.linalg.norm(e - s, axis=1, keepdims=True)
    low = np.minimum(s[:, 2], e[:, 2]) < np.median(xyz[ground, 2]) + 1.0
    assert (low & (np.abs(u[:, 2]) > np.cos(np.radians(25)))).sum() >= 2


def test_the_capsules_picture_is_written(run, tmp_path):
    out, xyz, ground = run
    png = capsule_figure(out, xyz, ground, tmp_path / "capsules.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
