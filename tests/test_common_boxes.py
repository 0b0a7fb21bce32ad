"""IoU of image boxes (stages.common.boxes) against worked examples and its invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stages.common.boxes import box_area, iou_matrix, paired_iou


def test_iou_matrix_by_hand():
    a = np.array([[0, 0, 10, 10], [0, 0, 2, 2]], float)
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 10, 10]], float)
    iou = iou_matrix(a, b)
    # 10x10 boxes shifted by 5: intersection 5*10 = 50, union 100 + 100 - 50 = 150
    assert iou[0, 0] == pytest.approx(50 / 150)
    assert iou[0, 1] == 0.0
    assert iou[0, 2] == pytest.approx(1.0)
    # a 2x2 box inside a 10x10 box: 4 / 100
    assert iou[1, 2] == pytest.approx(4 / 100)
    assert iou_matrix(np.zeros((0, 4)), b).shape == (0, 3)


def test_iou_of_worked_examples():
    a = np.array([[0, 0, 2, 2], [0, 0, 1, 1]], float)
    b = np.array([[1, 1, 3, 3], [0, 0, 2, 2], [5, 5, 6, 6]], float)
    # overlap 1 px^2 of two 4 px^2 boxes: 1 / (4 + 4 - 1); a box inside another: its area over the larger one
    np.testing.assert_allclose(iou_matrix(a, b), [[1 / 7, 1.0, 0.0], [0.0, 1 / 4, 0.0]])


def test_degenerate_and_inverted_boxes_have_zero_area_and_iou():
    assert box_area(np.array([[0, 0, 3, 4], [5, 5, 4, 4]], float)).tolist() == [12.0, 0.0]
    point = np.array([[1, 1, 1, 1]], float)
    assert iou_matrix(point, point)[0, 0] == 0.0
    inverted = np.array([[10, 10, 0, 0]], float)
    assert iou_matrix(inverted, np.array([[0, 0, 10, 10]], float))[0, 0] == 0.0
    assert paired_iou(point, point)[0] == 0.0


boxes = st.lists(st.tuples(st.floats(0, 500), st.floats(0, 500), st.floats(0, 80), st.floats(0, 80)),
                 min_size=1, max_size=12).map(
    lambda r: np.array([(x, y, x + w, y + h) for x, y, w, h in r], float))


@settings(max_examples=100, deadline=None)
@given(boxes, boxes)
def test_iou_is_symmetric_bounded_and_paired_is_its_diagonal(a, b):
    iou = iou_matrix(a, b)
    assert iou.shape == (len(a), len(b))
    assert np.isfinite(iou).all() and (iou >= 0).all() and (iou <= 1 + 1e-12).all()
    np.testing.assert_array_equal(iou, iou_matrix(b, a).T)
    k = min(len(a), len(b))
    np.testing.assert_array_equal(paired_iou(a[:k], b[:k]), np.diagonal(iou)[:k])
