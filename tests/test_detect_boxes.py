"""Box utilities of the detect stage: greedy NMS, finalize, letterbox geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stages.common.boxes import iou_matrix
from stages.detect.boxes import Detections, clip_boxes, finalize, nms
from stages.detect.letterbox import Letterbox, letterbox


def test_nms_suppresses_overlaps_above_threshold_only():
    boxes = np.array([
        [0, 0, 10, 10],      # 0: best
        [1, 0, 11, 10],      # 1: IoU with 0 = 90 / 110 = 0.818 -> suppressed
        [5, 0, 15, 10],      # 2: IoU with 0 = 50 / 150 = 0.333 -> kept at 0.45
        [100, 100, 110, 110],  # 3: far away -> kept
    ], float)
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    assert nms(boxes, scores, 0.45).tolist() == [0, 2, 3]
    # at a threshold below 1/3 box 2 goes too
    assert nms(boxes, scores, 0.3).tolist() == [0, 3]
    # the cap keeps the best ones
    assert nms(boxes, scores, 0.45, max_keep=2).tolist() == [0, 2]
    # equal scores: lower index first (deterministic)
    assert nms(boxes[[3, 0]], np.array([0.5, 0.5]), 0.45).tolist() == [0, 1]


def test_finalize_thresholds_then_sorts_by_score():
    boxes = np.array([[0, 0, 10, 10], [50, 50, 60, 60], [0, 0, 10, 10.5], [80, 80, 90, 90]], float)
    d = finalize(Detections(boxes, [0.6, 0.9, 0.7, 0.54]), 0.55, 0.45, 1000)
    # 0.54 is below 0.55; box 0 overlaps box 2 (IoU 100/105) and loses to its higher score
    assert d.scores.tolist() == pytest.approx([0.9, 0.7])
    assert d.boxes[:, 0].tolist() == [50, 0]
    assert len(finalize(Detections.empty(), 0.55, 0.45, 1000)) == 0


def test_clip_boxes():
    b = clip_boxes(np.array([[-5, -1, 30, 12]], float), 20, 10)
    assert b.tolist() == [[0, 0, 20, 10]]


def test_letterbox_geometry_of_a_720p_frame():
    lb = Letterbox.fit(1280, 720, 640)
    # gain = min(640 / 720, 640 / 1280) = 0.5; 720 * 0.5 = 360 rows, (640 - 360) / 2 = 140 rows of padding
    assert lb.gain == 0.5
    assert (lb.inner_width, lb.inner_height, lb.left, lb.top) == (640, 360, 0, 140)
    # odd padding: 1000 x 563 -> gain 0.64, 563 * 0.64 = 360.32 -> 360 rows, 280 to split: 140 / 140
    lb2 = Letterbox.fit(1000, 563, 640)
    assert (lb2.inner_height, lb2.top) == (360, 140)
    # 640 x 401 -> 401 rows, 239 to split: 119 on top, 120 below (the extra pixel goes down)
    assert Letterbox.fit(640, 401, 640).top == 119


def test_letterbox_pads_with_grey_and_places_the_image():
    img = np.zeros((720, 1280, 3), np.uint8)
    img[:, :] = (10, 20, 30)
    canvas, lb = letterbox(img, 640, 114)
    assert canvas.shape == (640, 640, 3)
    assert (canvas[: lb.top] == 114).all() and (canvas[lb.top + lb.inner_height:] == 114).all()
    assert (canvas[lb.top:lb.top + lb.inner_height] == (10, 20, 30)).all()


@settings(max_examples=60, deadline=None)
@given(w=st.integers(16, 3000), h=st.integers(16, 3000), fx=st.floats(0, 1), fy=st.floats(0, 1),
       fw=st.floats(0, 1), fh=st.floats(0, 1))
def test_letterbox_round_trip(w, h, fx, fy, fw, fh):
    """Source -> network -> source is the identity for boxes inside the image."""
    lb = Letterbox.fit(w, h, 640)
    x1, y1 = fx * w, fy * h
    box = np.array([[x1, y1, x1 + fw * (w - x1), y1 + fh * (h - y1)]])
    back = lb.to_source(lb.to_input(box))
    # float32 storage of the result: relative error ~6e-8 of coordinates up to 3000 px
    np.testing.assert_allclose(back, box, atol=1e-3)


def _greedy_reference(boxes, scores, thr):
    """NMS written the slow, obvious way: take the best remaining box, drop everything over thr with it."""
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        order = [j for j in order if iou_matrix(boxes[i:i + 1], boxes[j:j + 1])[0, 0] <= thr]
    return keep


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 60), st.floats(0.1, 0.9))
def test_nms_matches_the_obvious_greedy_algorithm(seed, n, thr):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, (n, 2))
    wh = rng.uniform(5, 40, (n, 2))
    boxes = np.column_stack([xy, xy + wh])
    scores = rng.choice(np.linspace(0, 1, 7), n)  # many ties
    assert nms(boxes, scores, thr).tolist() == _greedy_reference(boxes, scores, thr)


def test_nms_box_by_box_path_equals_the_matrix_path(monkeypatch):
    import stages.detect.boxes as boxes_module

    rng = np.random.default_rng(3)
    n = 400
    xy = rng.uniform(0, 300, (n, 2))
    boxes = np.column_stack([xy, xy + rng.uniform(5, 60, (n, 2))])
    scores = rng.choice(np.linspace(0, 1, 11), n)
    matrix = nms(boxes, scores, 0.45, max_keep=50)
    monkeypatch.setattr(boxes_module, "_NMS_MATRIX", 0)  # force the path used above 1024 boxes
    assert nms(boxes, scores, 0.45, max_keep=50).tolist() == matrix.tolist()
    assert len(matrix) == 50
