"""The branch evaluation's clearance reference: a capsule is compared with the true wood it covers.

World: the vehicle drives 10 m east along y = 0 with the default box (its left face at y = 0.7 - 0.15 = 0.55 m,
the camera sitting 0.15 m left of the box's centre line); a horizontal branch points at the drive from y = 2.0 to
y = 1.0 (radius 1 cm, height 1 m), in two collinear cylinders 2.0 -> 1.5 and 1.5 -> 1.0 m. The clearance of a
point at y is ``y - 0.55 - r - m`` with m = 0.06 m.
"""

from __future__ import annotations

import numpy as np
import pytest

from stages.branches import clearance as cl
from stages.branches import evaluate as ev
from stages.branches.config import VehicleConfig

R = 0.01
"""branch radius [m]"""
FACE_Y = 0.55
"""left face of the swept volume [m]"""
CFG = VehicleConfig()


def _sweep() -> cl.Sweep:
    x = np.linspace(0.0, 10.0, 201)
    centres = np.c_[x, np.zeros_like(x), np.full_like(x, 1.75)]
    return cl.sweep(centres, np.arange(len(x), dtype=np.int64), CFG)


def _branch(y_ends: list[float]) -> ev.Cylinders:
    """Collinear cylinders between consecutive ``y_ends`` at x = 5 m, z = 1 m."""
    a = np.array([[5.0, y, 1.0] for y in y_ends[:-1]])
    b = np.array([[5.0, y, 1.0] for y in y_ends[1:]])
    n = len(a)
    return ev.Cylinders(a, b, np.full(n, R), np.full(n, R), np.zeros(n, np.int64), np.array(["branch"] * n))


def _covered(cyl: ev.Cylinders, y0: float, y1: float) -> float:
    s, e = np.array([[5.0, y0, 1.0]]), np.array([[5.0, y1, 1.0]])
    cp, cseg, _ = ev._samples(s, e)
    return float(ev.covered_clearance(cp, cseg, 1, cyl, _sweep(), CFG)[0])


def _d(y: float) -> float:
    return y - FACE_Y - R - CFG.margin_m


def test_a_capsule_on_the_far_half_is_compared_with_the_far_half():
    # the wood within r + TOL of the capsule's centreline reaches r + TOL past its near end (y = 1.5), so the
    # reference lies in [d(1.5 - r - TOL), d(1.5)], one axis step (STEP_M) of slack; the whole branch's
    # closest approach d(1.0) = 0.38 m is 0.46 m below it
    got = _covered(_branch([2.0, 1.0]), 2.0, 1.5)
    assert _d(1.5 - R - ev.TOL_M) - ev.STEP_M <= got <= _d(1.5) + 1e-9
    assert got > _d(1.0) + 0.4


def test_a_capsule_over_two_cylinders_of_a_branch_takes_the_nearer_one():
    got = _covered(_branch([2.0, 1.5, 1.0]), 1.9, 1.2)
    assert _d(1.2 - R - ev.TOL_M) - ev.STEP_M <= got <= _d(1.2) + 1e-9


def test_a_capsule_on_no_wood_has_no_reference():
    assert _covered(_branch([2.0, 1.0]), 3.0, 2.5) == pytest.approx(np.inf)
