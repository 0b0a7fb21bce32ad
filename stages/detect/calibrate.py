"""Fitting the colour detector's score weights on a labelled set (never on an evaluation set).

``fit_color_score`` runs the candidate stage of :class:`~stages.detect.color.ColorDetector` over the
images, labels every candidate by whether it overlaps a true box at IoU >= ``iou_threshold``, fits
the logistic weights, and shifts the bias so the F1-optimal threshold of the finished detector
(after NMS) is ``config.conf_threshold``. The result is what ``detect.color.score_weights`` holds.
"""

from __future__ import annotations

import logging
from typing import Sequence

import numpy as np

from schemas.errors import InputDataError
from stages.common.boxes import iou_matrix
from stages.detect.boxes import Detections, finalize
from stages.detect.color import ColorDetector
from stages.detect.color_score import fit_logistic, logit, operating_shift, sigmoid
from stages.detect.config import DetectConfig
from stages.detect.evaluate import DetectionMetrics, evaluate

log = logging.getLogger(__name__)


def fit_color_score(samples: Sequence[tuple[np.ndarray, np.ndarray]], config: DetectConfig, *,
                    iou_threshold: float = 0.5, l2: float = 1e-2) -> tuple[tuple[float, ...], DetectionMetrics]:
    """Score weights for ``config.color`` fitted on ``samples`` = ``[(image_bgr, true_boxes (M, 4) px), ...]``.

    Returns the weights (bias first, the order of ``ColorConfig.score_weights``) and the metrics of
    the refitted detector on the same samples (optimistic: they are the fit set).
    """
    det = ColorDetector(config)
    cands = [det.candidates(img) for img, _ in samples]
    truths = [np.asarray(gt, np.float64).reshape(-1, 4) for _, gt in samples]
    x = np.concatenate([c[1] for c in cands]) if cands else np.zeros((0, 6))
    y = np.concatenate([
        (iou_matrix(b, gt).max(1) >= iou_threshold) if len(gt) and len(b) else np.zeros(len(b), bool)
        for (b, _), gt in zip(cands, truths, strict=True)]) if cands else np.zeros(0, bool)
    if not y.any() or y.all():
        raise InputDataError(f"cannot fit the colour score: {int(y.sum())} of {len(y)} candidates match a true box "
                             f"at IoU >= {iou_threshold}; the fit needs both hits and misses")
    w = fit_logistic(x, y, l2)
    log.info("score fit on %d candidates (%d hits) from %d images", len(y), int(y.sum()), len(samples))

    def run(weights) -> DetectionMetrics:
        preds = []
        for b, xi in cands:
            d = finalize(Detections(b, sigmoid(logit(xi, weights))), 0.0, config.nms_iou, config.max_detections)
            preds.append((d.boxes, d.scores))
        return evaluate(preds, truths, iou_threshold=iou_threshold, score_threshold=config.conf_threshold)

    before = run(w)
    w[0] += operating_shift(before.best_f1_threshold, config.conf_threshold)
    return tuple(float(v) for v in w), run(w)
