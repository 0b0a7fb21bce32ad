"""Detector evaluation against ground-truth boxes: precision, recall, F1 at a threshold, and AP.

Matching (COCO style): within each image, detections are taken in descending
score order and each one is matched to the still unmatched ground-truth box
it overlaps most, if that IoU is at least ``iou_threshold``; a matched
detection is a true positive, an unmatched one a false positive, and a
ground-truth box nobody matched a false negative.

AP is the all-point interpolated average precision (PASCAL VOC 2010 onwards,
the area under the precision envelope): detections of all images are ranked
by score, ``precision(r)`` is replaced by ``max_{r' >= r} precision(r')``, and
the envelope is integrated over recall. With ``iou_threshold = 0.5`` it is
AP50. No 101-point sampling (that is COCO's variant; it differs by < 1 %).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

from stages.common.boxes import iou_matrix


def match_image(boxes: np.ndarray, scores: np.ndarray, gt: np.ndarray, iou_threshold: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Match one image's detections to its ground truth.

    Inputs: ``boxes (N, 4)`` and ``scores (N,)`` of the detections, ``gt (M, 4)``
    true boxes, all ``x1, y1, x2, y2`` [px]. Returns ``tp (N,)`` bool (in the
    input order) and ``matched (N,)`` int: the index of the matched true box or -1.
    """
    n = len(scores)
    tp = np.zeros(n, bool)
    matched = np.full(n, -1, np.int64)
    if n == 0 or len(gt) == 0:
        return tp, matched
    iou = iou_matrix(boxes, gt)
    free = np.ones(len(gt), bool)
    for i in np.lexsort((np.arange(n), -np.asarray(scores, np.float64))):
        cand = np.where(free, iou[i], -1.0)
        j = int(np.argmax(cand))
        if cand[j] >= iou_threshold:
            tp[i], matched[i], free[j] = True, j, False
    return tp, matched


def average_precision(scores: np.ndarray, tp: np.ndarray, n_gt: int) -> tuple[float, np.ndarray, np.ndarray]:
    """All-point interpolated AP from pooled detections.

    Inputs: ``scores (N,)`` and ``tp (N,)`` flags of every detection of the
    dataset, ``n_gt`` the number of true boxes. Returns ``(ap, recall,
    precision)``, the curves in descending score order (ties keep input order).
    AP is NaN when there is no true box.
    """
    order = np.lexsort((np.arange(len(scores)), -np.asarray(scores, np.float64)))
    hits = np.asarray(tp, bool)[order]
    ctp = np.cumsum(hits)
    cfp = np.cumsum(~hits)
    if n_gt == 0:
        return float("nan"), np.zeros(len(hits)), np.zeros(len(hits))
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + cfp, 1)
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[0.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    step = np.flatnonzero(mrec[1:] != mrec[:-1])
    ap = float(np.sum((mrec[step + 1] - mrec[step]) * mpre[step + 1]))
    return ap, recall, precision


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else float("nan")


@dataclass(frozen=True)
class DetectionMetrics:
    """Scores of a detector on a labelled set; NaN where undefined (no detections or no true boxes)."""

    images: int
    """images evaluated"""
    true_boxes: int
    """ground-truth boxes"""
    iou_threshold: float
    """IoU a detection needs with a true box to count as a hit"""
    score_threshold: float
    """operating threshold of precision / recall / F1"""
    detections: int
    """detections with score >= score_threshold"""
    tp: int
    fp: int
    fn: int
    precision: float
    recall: float
    f1: float
    ap: float
    """all-point interpolated AP at iou_threshold over every detection passed in (AP50 for IoU 0.5)"""
    best_f1: float
    """the highest F1 over all score thresholds"""
    best_f1_threshold: float
    """the score threshold reaching best_f1"""
    per_image: list[dict] = field(default_factory=list)
    """per image: name, true boxes, tp, fp, fn at the operating threshold"""

    def to_dict(self) -> dict:
        """JSON-able: NaN becomes None."""
        d = asdict(self)
        return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in d.items()}


def evaluate(predictions: Sequence[tuple[np.ndarray, np.ndarray]], truths: Sequence[np.ndarray], *,
             iou_threshold: float = 0.5, score_threshold: float = 0.55,
             names: Sequence[str] | None = None) -> DetectionMetrics:
    """Evaluate detections of many images.

    Inputs: ``predictions[i] = (boxes (N_i, 4), scores (N_i,))`` and
    ``truths[i] = (M_i, 4)`` for image ``i`` [px]; pass every detection (also
    those below the operating threshold) so AP covers the whole curve.
    """
    if len(predictions) != len(truths):
        raise ValueError(f"evaluate: {len(predictions)} prediction lists for {len(truths)} images")
    all_scores, all_tp, per_image = [], [], []
    tp_op = fp_op = 0
    n_gt = 0
    for k, ((boxes, scores), gt) in enumerate(zip(predictions, truths, strict=True)):
        scores = np.asarray(scores, np.float64).reshape(-1)
        gt = np.asarray(gt, np.float64).reshape(-1, 4)
        tp, _ = match_image(boxes, scores, gt, iou_threshold)
        # matching is greedy in score order, so the hits above the threshold do not depend on the
        # detections below it: the operating point can be read from the same match
        op = scores >= score_threshold
        t, f = int((tp & op).sum()), int((~tp & op).sum())
        tp_op, fp_op, n_gt = tp_op + t, fp_op + f, n_gt + len(gt)
        per_image.append({"image": names[k] if names is not None else str(k), "true_boxes": int(len(gt)),
                          "tp": t, "fp": f, "fn": int(len(gt)) - t})
        all_scores.append(scores)
        all_tp.append(tp)
    scores = np.concatenate(all_scores) if all_scores else np.zeros(0)
    tps = np.concatenate(all_tp) if all_tp else np.zeros(0, bool)
    ap, rec, prec = average_precision(scores, tps, n_gt)
    precision, recall = _ratio(tp_op, tp_op + fp_op), _ratio(tp_op, n_gt)
    f1 = _ratio(2 * tp_op, 2 * tp_op + fp_op + (n_gt - tp_op))
    best_f1, best_thr = float("nan"), float("nan")
    if len(rec) and n_gt:
        f1s = 2 * prec * rec / np.maximum(prec + rec, 1e-12)
        # only the last of a run of equal scores is a threshold one can actually choose
        ranked = np.sort(scores)[::-1]
        last = np.r_[ranked[1:] != ranked[:-1], True]
        k = int(np.argmax(np.where(last, f1s, -1.0)))
        best_f1, best_thr = float(f1s[k]), float(ranked[k])
    return DetectionMetrics(
        images=len(truths), true_boxes=n_gt, iou_threshold=iou_threshold, score_threshold=score_threshold,
        detections=tp_op + fp_op, tp=tp_op, fp=fp_op, fn=n_gt - tp_op, precision=precision, recall=recall,
        f1=f1, ap=ap, best_f1=best_f1, best_f1_threshold=best_thr, per_image=per_image)
