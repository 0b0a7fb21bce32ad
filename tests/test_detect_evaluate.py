"""Detector evaluation: matching, precision/recall/F1 at a threshold and all-point AP, derived by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stages.detect.evaluate import average_precision, evaluate, match_image


def _box(x, y, s=10.0):
    return [x, y, x + s, y + s]


def test_match_image_is_greedy_in_score_order():
    gt = np.array([_box(0, 0), _box(100, 0)])
    boxes = np.array([_box(2, 0), _box(0, 0), _box(101, 0)])
    # the 0.5 box overlaps gt 0 perfectly but comes after the 0.9 box (IoU 80/120 = 0.67), which takes it
    tp, matched = match_image(boxes, np.array([0.9, 0.5, 0.7]), gt, 0.5)
    assert tp.tolist() == [True, False, True]
    assert matched.tolist() == [0, -1, 1]


def test_match_prefers_the_best_free_true_box():
    gt = np.array([_box(0, 0), _box(4, 0)])
    # box at x = 3 overlaps gt 0 by 7/13 and gt 1 by 9/11: it takes gt 1, leaving gt 0 for the next box
    boxes = np.array([_box(3, 0), _box(1, 0)])
    tp, matched = match_image(boxes, np.array([0.9, 0.8]), gt, 0.5)
    assert matched.tolist() == [1, 0]


def _scenario():
    """Two images, three true boxes, five detections: TP, FP, FP (duplicate), TP, FP (poor overlap)."""
    truths = [np.array([_box(0, 0), _box(50, 0)]), np.array([_box(0, 50)])]
    preds = [
        (np.array([_box(0, 0), _box(1, 0), _box(56, 0)]), np.array([0.9, 0.7, 0.5])),
        (np.array([_box(200, 200), _box(0, 51)]), np.array([0.8, 0.6])),
    ]
    return preds, truths


def test_average_precision_by_hand():
    preds, truths = _scenario()
    m = evaluate(preds, truths, iou_threshold=0.5, score_threshold=0.55)
    # ranked: 0.9 TP, 0.8 FP, 0.7 FP (duplicate of the first), 0.6 TP (IoU 90/110), 0.5 FP (IoU 40/160)
    # recall 1/3 1/3 1/3 2/3 2/3, precision 1 1/2 1/3 1/2 2/5; envelope 1 up to recall 1/3, then 1/2
    assert m.ap == pytest.approx(1 / 3 * 1 + 1 / 3 * 1 / 2)
    # at 0.55 the first four are kept: TP 2, FP 2, FN 1
    assert (m.tp, m.fp, m.fn, m.detections, m.true_boxes) == (2, 2, 1, 4, 3)
    assert m.precision == pytest.approx(2 / 4)
    assert m.recall == pytest.approx(2 / 3)
    assert m.f1 == pytest.approx(2 * 2 / (2 * 2 + 2 + 1))
    # F1 by cut: 1 kept 2/(2+0+2) = 1/2; 2 kept 2/5; 3 kept 2/6; 4 kept 4/7; 5 kept 4/8: best 4/7 at 0.6
    assert m.best_f1 == pytest.approx(4 / 7)
    assert m.best_f1_threshold == pytest.approx(0.6)
    assert [p["tp"] for p in m.per_image] == [1, 1]


def test_average_precision_perfect_and_worst():
    assert average_precision(np.array([0.9, 0.8]), np.array([True, True]), 2)[0] == pytest.approx(1.0)
    # one hit ranked below one false alarm: precision 1/2 at recall 1
    assert average_precision(np.array([0.9, 0.8]), np.array([False, True]), 1)[0] == pytest.approx(0.5)
    # half the true boxes never found: AP is capped by the recall reached
    assert average_precision(np.array([0.9]), np.array([True]), 2)[0] == pytest.approx(0.5)
    assert average_precision(np.zeros(0), np.zeros(0, bool), 3)[0] == 0.0
    assert math.isnan(average_precision(np.array([0.9]), np.array([False]), 0)[0])


def test_undefined_metrics_are_nan_and_serialise_as_none():
    m = evaluate([(np.zeros((0, 4)), np.zeros(0))], [np.array([_box(0, 0)])])
    assert m.recall == 0.0 and m.fn == 1
    assert math.isnan(m.precision)
    assert m.to_dict()["precision"] is None
    with pytest.raises(ValueError):
        evaluate([], [np.zeros((0, 4))])


def test_iou_threshold_changes_hits():
    preds, truths = _scenario()
    # the 0.6 detection overlaps its true box by 90/110 = 0.818: a hit at 0.8, a miss at 0.85
    assert evaluate(preds, truths, iou_threshold=0.8).tp == 2
    assert evaluate(preds, truths, iou_threshold=0.85).tp == 1
