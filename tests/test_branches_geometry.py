"""The branches stage on small worlds with known answers: cylinders of known axis and radius, clearance to a
box of known placement, Morton codes of known points, a run without LiDAR."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.reports.base import validate_report
from schemas.reports.branches import BranchesReport
from schemas.semantic import MapClass
from stages.branches import BranchesConfig, branches
from stages.branches import clearance as cl
from stages.branches.config import VehicleConfig
from stages.branches.morton import morton_codes, morton_order
from tests.worlds import branches as wb

CFG = BranchesConfig()


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    path = tmp_path_factory.mktemp("branches") / "points.parquet"
    return branches(wb.semantic_map(wb.world(), path), wb.drive(), config=CFG)


def _caps(out) -> dict[str, np.ndarray]:
    t = out["branch_capsules"]
    g = lambda p: np.stack([t.column(f"{p}{a}_m").to_numpy() for a in "xyz"], 1)
    return {"start": g("start_"), "end": g("end_"), "radius": t.column("radius_m").to_numpy(),
            "clearance": t.column("clearance_m").to_numpy()}


def test_each_cylinder_is_one_capsule_on_its_axis_with_its_radius(three):
    c = _caps(three)
    assert len(c["radius"]) == len(wb.THREE)
    for cyl in wb.THREE:
        mid = (np.asarray(cyl.start) + cyl.axis * cyl.length / 2)
        k = int(np.argmin(np.linalg.norm((c["start"] + c["end"]) / 2 - mid, axis=1)))
        u = (c["end"][k] - c["start"][k]) / np.linalg.norm(c["end"][k] - c["start"][k])
        # the axis is the principal axis of hundreds of token centres spread evenly round the surface: its
        # direction is off by far less than a degree; 2 degrees leaves room for the cells' quantisation
        assert np.degrees(np.arccos(min(abs(u @ cyl.axis), 1.0))) < 2.0
        # endpoints: the extreme token centres lie within half a cell (12-16 mm here) of the true ends, the
        # capsule adds half a cell, and the surface noise is 2 mm: within one cell (32 mm) + 3 sigma
        ends = sorted([c["start"][k], c["end"][k]], key=lambda p: float((p - cyl.start) @ cyl.axis))
        assert np.linalg.norm(ends[0] - cyl.start) < 0.032 + 0.006
        assert np.linalg.norm(ends[1] - cyl.end) < 0.032 + 0.006
        # radius: median distance of surface points with sigma = 2 mm noise is sqrt(r^2 + sigma^2) ~ r + 0.2 mm
        # for r >= 12 mm; an axis offset d adds d^2 / 2r (< 0.5 mm for d < 3 mm); 1.5 mm bounds both
        assert abs(c["radius"][k] - cyl.radius) < 0.0015


def test_clearance_of_the_cylinders_is_their_distance_to_the_box_side(three):
    # drive along +x at y = 0; the camera sits 0.15 m left of the vehicle's centre, the box reaches 0.7 m left
    # of the centre: its side is at y = 0.55. A vertical trunk at y = 1.4 of radius 0.03 spans the box's
    # height, so d = (1.4 - 0.55) - 0.03 - 0.06
    c = _caps(three)
    trunk = int(np.argmin(np.abs(c["start"][:, 0] - 1.0) + np.abs(c["end"][:, 0] - 1.0)))
    # the token centres are means of grid cells that cut the circle into unequal arcs, which moves the fitted
    # axis by up to about a sixth of a cell (5 mm of 32); with the radius's 1.5 mm (test above): 6.5 mm
    assert c["clearance"][trunk] == pytest.approx(1.4 - 0.55 - 0.03 - 0.06, abs=0.0065)


def test_clearance_inside_beside_and_beyond_the_swept_box():
    v = VehicleConfig()
    x = np.arange(0.0, 2.01, 0.1)
    sw = cl.sweep(np.c_[x, np.zeros_like(x), np.zeros_like(x)], np.arange(len(x)), v)
    start = np.array([[1.0, 0.0, -1.0],    # inside the box: distance 0
                      [1.0, 1.55, -1.0],   # beside it, 1.0 m left of its side at y = 0.55
                      [4.0, 0.0, -1.0]])   # ahead of the last pose: its box ends 1.0 m ahead of the origin
    end = start + [[0.0, 0.0, 0.2], [0.0, 0.0, 0.2], [0.5, 0.0, 0.0]]
    r = np.array([0.01, 0.02, 0.03])
    d, stamp = cl.clearance(start, end, r, sw, v)
    # the last pose's vehicle origin is at x = 2.0, its box reaches x = 3.0: the capsule starts 1.0 m beyond
    assert d == pytest.approx([0.0 - 0.01 - 0.06, 1.0 - 0.02 - 0.06, 1.0 - 0.03 - 0.06], abs=1e-9)
    assert stamp[2] == len(x) - 1


def test_headings_follow_the_path_and_a_path_that_never_moves_heads_east():
    # east 1 m, stand still twice, then north 1 m: with a 0.1 m window the chord is east before the corner and
    # north after it, and horizontal unit vectors everywhere
    c = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0.5]])
    h = cl.headings(c, 0.1)
    assert np.allclose(np.linalg.norm(h, axis=1), 1.0) and np.allclose(h[:, 2], 0.0)
    assert np.allclose(h[0], [1, 0, 0]) and np.allclose(h[-1], [0, 1, 0])
    assert np.allclose(cl.headings(np.zeros((4, 3)), 0.5), [1, 0, 0])


def test_morton_codes_interleave_x_lowest():
    # with 1 bit per axis the corners of the unit cube are the codes 0-7: x bit 0, y bit 1, z bit 2
    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    assert morton_codes(corners, 1).tolist() == list(range(8))
    # 21 bits: the far corner sets all 63 bits
    assert int(morton_codes(corners, 21)[-1]) == 2 ** 63 - 1
    # equal codes are ordered by range, then coordinates
    p = np.array([[0.0, 0, 0], [1e-9, 0, 0], [1.0, 1.0, 1.0]])
    assert morton_order(p, np.array([2.0, 1.0, 0.0]), 4).tolist() == [1, 0, 2]


def test_wood_labels_drop_the_leaf_points(tmp_path):
    xyz = wb.world()
    cls = np.full(len(xyz), int(MapClass.WOOD), np.int8)
    # a leaf-labelled copy of the points 0.3 m higher up: dropped with the labels, kept without
    leaves = xyz + [0.0, 0.0, 0.3]
    ref = wb.semantic_map(np.vstack([xyz, leaves]), tmp_path / "p.parquet",
                          np.r_[cls, np.full(len(xyz), int(MapClass.LEAF), np.int8)])
    on = branches(ref, wb.drive(), config=BranchesConfig(use_wood_labels=True))["branches_report"]
    off = branches(ref, wb.drive(), config=CFG)["branches_report"]
    assert on["tokens"]["used_points"] == len(xyz) and on["tokens"]["wood_labels_used"]
    assert off["tokens"]["used_points"] == 2 * len(xyz) and not off["tokens"]["wood_labels_used"]


def test_without_lidar_the_outputs_are_empty_and_the_report_says_why(tmp_path):
    out = branches(wb.semantic_map(np.zeros((0, 3)), tmp_path / "p.parquet"), wb.drive(), config=CFG)
    assert out["branch_capsules"].num_rows == 0
    rep = validate_report(BranchesReport, out["branches_report"], "branches_report.json")
    assert rep.skipped and "LiDAR" in rep.skipped and rep.capsules == 0 and rep.tokens is None


def test_the_report_validates_and_lists_the_closest_first(three):
    rep = validate_report(BranchesReport, three["branches_report"], "branches_report.json")
    d = [a.clearance_m for a in rep.closest_approaches]
    assert d == sorted(d) and len(d) == rep.capsules == 3
    # one capsule per diameter bin of the paper: 24 mm, 40 mm and 61 mm
    assert rep.capsules_by_diameter_mm == {"<6": 0, "6-10": 0, "11-20": 0, "21-40": 2, "41-94": 1, ">94": 0}
