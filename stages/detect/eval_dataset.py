"""Running a detector over a labelled dataset and scoring it (the library behind ``orchard eval-detect``)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from stages.detect.backends import make_detector
from stages.detect.config import DetectConfig
from stages.detect.datasets import LabelledImage, read_image
from stages.detect.evaluate import DetectionMetrics, evaluate

log = logging.getLogger(__name__)

CURVE_FLOOR = 0.001
"""detections down to this score are kept for the precision-recall curve (as in YOLO's val)"""


@dataclass(frozen=True)
class DatasetRun:
    """A detector's output on a dataset and its scores.

    ``predictions[i] = (boxes (N_i, 4), scores (N_i,))`` and ``truths[i] (M_i, 4)`` [px] for image
    ``names[i]``; ``undecodable`` lists the images that could not be read (scored as all-missed);
    ``seconds`` is the detector's wall time summed over images (decode excluded).
    """

    metrics: DetectionMetrics
    names: list[str]
    predictions: list[tuple[np.ndarray, np.ndarray]]
    truths: list[np.ndarray]
    undecodable: list[str]
    seconds: float


def evaluate_dataset(items: Sequence[LabelledImage], config: DetectConfig, *,
                     iou_threshold: float = 0.5) -> DatasetRun:
    """Detect in every image of ``items`` with ``config`` and score at ``config.conf_threshold``.

    The detector runs with its threshold lowered to :data:`CURVE_FLOOR` so AP covers the whole
    curve; precision, recall and F1 are read at the configured threshold (greedy NMS keeps the
    same boxes above a threshold whatever lower threshold it ran with).
    """
    floor = config.model_copy(update={"conf_threshold": min(CURVE_FLOOR, config.conf_threshold)})
    detector = make_detector(floor)
    names, preds, truths, bad = [], [], [], []
    seconds = 0.0
    for item in items:
        image, gt = read_image(item)
        names.append(item.name)
        if image is None:
            log.warning("%s: cannot decode the image; its %d true boxes count as missed", item.path, len(item.boxes))
            bad.append(item.name)
            preds.append((np.zeros((0, 4)), np.zeros(0)))
            # only the count matters: nothing can match a box of an image that was never read
            truths.append(np.zeros((len(item.boxes), 4)))
            continue
        # the detector sees the image as the detect stage decodes it (smaller, when it takes that)
        r = detector.reduction_for(image.shape[1], image.shape[0])
        small = read_image(item, r)[0] if r > 1 else image
        t0 = time.perf_counter()
        d = detector.detect(small, (image.shape[1], image.shape[0]))
        seconds += time.perf_counter() - t0
        preds.append((d.boxes, d.scores))
        truths.append(gt)
    metrics = evaluate(preds, truths, iou_threshold=iou_threshold, score_threshold=config.conf_threshold,
                       names=names)
    return DatasetRun(metrics, names, preds, truths, bad, seconds)


def box_diameters(truths: Sequence[np.ndarray]) -> np.ndarray:
    """``sqrt(w h)`` [px] of every true box (the size statistic behind ``color.fallback_diameter_px``)."""
    b = np.concatenate([np.asarray(t, np.float64).reshape(-1, 4) for t in truths]) if truths else np.zeros((0, 4))
    return np.sqrt(np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None))
