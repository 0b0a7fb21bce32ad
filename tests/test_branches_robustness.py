"""Recall of the branches stage under 15, 30 and 45 % structured point loss (paper 000: 93.4 / 91.2 / 88.1 %),
on a small world of twelve cylinders 20-60 mm across with leaf-sized holes punched into their surfaces."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from stages.branches import BranchesConfig, branches
from stages.branches.evaluate import FOUND_COVERAGE, axis_coverage
from tests.worlds import branches as wb

log = logging.getLogger(__name__)
CYLINDERS = wb.grid_of_cylinders()
HOLE_M = 0.04
"""hole radius [m]: a leaf's size, twice the chain's 48 mm link, so a hole always breaks a chain"""


def _recall(xyz: np.ndarray, path) -> float:
    out = branches(wb.semantic_map(xyz, path), wb.drive(), config=BranchesConfig())
    t = out["branch_capsules"]
    g = lambda p: np.stack([t.column(f"{p}{a}_m").to_numpy() for a in "xyz"], 1)
    start = np.array([c.start for c in CYLINDERS])
    end = np.array([c.end for c in CYLINDERS])
    r = np.array([c.radius for c in CYLINDERS])
    return float((axis_coverage(start, end, r, r, g("start_"), g("end_")) >= FOUND_COVERAGE).mean())


@pytest.mark.parametrize("loss", [0.15, 0.30, 0.45])
def test_recall_under_structured_point_loss(tmp_path, loss):
    xyz = wb.world(CYLINDERS, per_m2=20_000, noise_m=0.003)
    full = _recall(xyz, tmp_path / "full.parquet")
    lossy = _recall(wb.occlude(xyz, loss, HOLE_M, seed=int(loss * 100)), tmp_path / "lossy.parquet")
    log.warning("branches recall at %.0f %% structured loss: %.1f %% (no loss: %.1f %%)", 100 * loss, 100 * lossy,
                100 * full)
    # without loss every cylinder is found (cylinders of the geometry test's sizes, sampled as densely)
    assert full == 1.0
    # a hole removes at most an 80 mm stretch of an axis and breaks the chain there (80 mm > the 48 mm link),
    # but every stretch left of at least min_tokens cells (~100 mm) is a capsule of its own, and the coverage
    # tolerance gives back 30 mm at each capsule end; a cylinder is lost only where the holes leave no such
    # stretch over half its length. That cannot be bounded tightly for random holes: we ask for two thirds
    # of the cylinders at every level (the recall reached is logged and quoted in the note)
    assert lossy >= 2 / 3
