"""The fusion's box members, every box of a frame tested at once, against the definition for one box: the rows in
the 2D box, then in the 3D box at the median depth of the box's central rows (paper 004 Eq. 7-10), compared
in the float32 of the frame's view as a one-box test against Python floats compares them."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.types import Intrinsics
from stages.semantic.config import FusionConfig
from stages.semantic.fusion import FrameView, box_members, pixel_columns

K = Intrinsics(fx=256.0, fy=256.0, cx=256.0, cy=160.0, width=512, height=320)


def one_box(v: FrameView, box: np.ndarray, cfg: FusionConfig, constrain: bool) -> np.ndarray:
    """The definition, one box at a time, with NumPy's own median (in v's float32)."""
    x1, y1, x2, y2 = (float(b) for b in box)
    u = v.uv[:, 0].astype(np.float64)
    rows = np.flatnonzero((u >= x1) & (u <= x2) & (v.uv[:, 1] >= y1) & (v.uv[:, 1] <= y2))
    rows = rows[np.argsort(np.clip(v.uv[rows, 0].astype(np.int64), 0, K.width - 1), kind="stable")]
    if not constrain or not len(rows):
        return rows
    w, h = x2 - x1, y2 - y1
    f = cfg.box_centre_fraction / 2
    cu, cv = (x1 + x2) / 2, (y1 + y2) / 2
    uv = v.uv[rows]
    central = (np.abs(uv[:, 0] - cu) <= f * w) & (np.abs(uv[:, 1] - cv) <= f * h)
    if not central.any():
        return rows[:0]
    zc = float(np.median(v.Xc[rows[central], 2]))
    w3, h3 = zc * w / K.fx, zc * h / K.fy
    d3 = max(w3, cfg.min_box_depth_m)
    xc, yc = zc * (cu - K.cx) / K.fx, zc * (cv - K.cy) / K.fy
    X = v.Xc[rows]
    inside = (np.abs(X[:, 0] - xc) <= w3 / 2) & (np.abs(X[:, 1] - yc) <= h3 / 2) & (np.abs(X[:, 2] - zc) <= d3 / 2)
    return rows[inside]


def _frame(rng: np.random.Generator, n: int) -> FrameView:
    """Points in front of the camera, some on a few box-sized clusters (an apple's points at one depth, the
    leaves around it nearer or farther), their pixels on a coarse grid so that many sit exactly on box edges."""
    z = rng.uniform(0.5, 4.0, n)
    uv = np.round(np.c_[rng.uniform(0, K.width, n), rng.uniform(0, K.height, n)] * 4) / 4
    x, y = (uv[:, 0] - K.cx) * z / K.fx, (uv[:, 1] - K.cy) * z / K.fy
    return FrameView(np.arange(n), uv.astype(np.float32), np.c_[x, y, z].astype(np.float32))


@pytest.mark.parametrize("constrain", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_all_boxes_at_once_give_each_box_s_rows_of_the_one_box_definition(seed, constrain):
    rng = np.random.default_rng(seed)
    v = _frame(rng, 4000)
    cfg = FusionConfig()
    c = np.c_[rng.uniform(-20, K.width + 20, 40), rng.uniform(-20, K.height + 20, 40)]
    size = rng.uniform(0.5, 60, (40, 2))
    boxes = np.c_[c - size / 2, c + size / 2]
    boxes[:5] = np.round(boxes[:5] * 4) / 4  # edges exactly on the pixel grid of the points
    boxes[5] = [10.0, 10.0, 10.0, 10.0]  # a degenerate box
    by_column, column_sorted = pixel_columns(v, K)
    got = box_members(v, boxes, K, cfg, constrain, by_column, column_sorted)
    assert len(got) == len(boxes)
    for j, rows in enumerate(got):
        want = one_box(v, boxes[j], cfg, constrain)
        np.testing.assert_array_equal(rows, want)


def test_an_even_count_of_central_rows_takes_the_float32_mean_of_the_middle_two():
    # two central points at depths whose float32 mean differs from their float64 mean rounded to float32
    z = np.array([1.0000001, 1.0000002, 1.0], np.float32)
    uv = np.array([[256.0, 160.0], [256.5, 160.0], [258.0, 160.0]], np.float32)
    xyz = np.c_[(uv[:, 0] - K.cx) * z / K.fx, (uv[:, 1] - K.cy) * z / K.fy, z].astype(np.float32)
    v = FrameView(np.arange(3), uv, xyz)
    boxes = np.array([[255.0, 159.0, 259.0, 161.0]])
    cfg = FusionConfig(box_centre_fraction=0.5)
    got = box_members(v, boxes, K, cfg, True, *pixel_columns(v, K))[0]
    np.testing.assert_array_equal(np.sort(got), np.sort(one_box(v, boxes[0], cfg, True)))


def test_no_boxes_give_no_member_lists():
    v = _frame(np.random.default_rng(0), 10)
    assert box_members(v, np.zeros((0, 4)), K, FusionConfig(), True, *pixel_columns(v, K)) == []


def test_a_point_on_a_box_edge_that_float32_cannot_hold_is_tested_in_float32():
    # box edges at k + 0.1 px (not float32 numbers); the points' v at the edges' float32 roundings and their
    # float32 neighbours: a one-box test against Python floats compares in float32, so the rounding decides
    edges = 100.1 + np.arange(8)
    vs = np.concatenate([[np.nextafter(np.float32(e), np.float32(-1e9)), np.float32(e),
                          np.nextafter(np.float32(e), np.float32(1e9))] for e in edges]).astype(np.float32)
    uv = np.c_[np.full(len(vs), 256.0, np.float32), vs]
    xyz = np.c_[np.zeros(len(vs)), (vs - K.cy) / K.fy, np.ones(len(vs))].astype(np.float32)
    v = FrameView(np.arange(len(vs)), uv, xyz)
    boxes = np.array([[250.0, e, 260.0, e + 20.0] for e in edges] + [[250.0, e - 20.0, 260.0, e] for e in edges])
    got = box_members(v, boxes, K, FusionConfig(), False, *pixel_columns(v, K))
    for j, rows in enumerate(got):
        np.testing.assert_array_equal(rows, one_box(v, boxes[j], FusionConfig(), False))
