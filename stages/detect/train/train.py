"""The training loop (AdamW, warm-up then cosine learning rate, an exponential moving average of the
weights) and the validation that scores a network exactly as the ``onnx`` backend will run it."""

from __future__ import annotations

import copy
import logging
import math
import time

import numpy as np
import torch

from stages.detect.boxes import Detections, finalize
from stages.detect.evaluate import evaluate
from stages.detect.letterbox import letterbox
from stages.detect.onnx import to_blob
from stages.detect.train.data import Sample, make_batch
from stages.detect.train.loss import focal_loss, giou_loss
from stages.detect.train.model import AppleNet, YoloLayout
from stages.detect.train.settings import TrainSettings
from stages.detect.yolo_decode import decode_yolo

log = logging.getLogger(__name__)

SIZE_MULTIPLE = 16
"""network input sides are multiples of the deepest stride [px]"""


def learning_rate(step: int, s: TrainSettings, total: int | None = None) -> float:
    """Linear warm-up over ``s.warmup`` steps, then cosine to 5 % at ``total`` (default ``s.steps``) steps."""
    total = s.steps if total is None else total
    if step < s.warmup:
        return s.lr * (step + 1) / s.warmup
    t = (step - s.warmup) / max(1, total - s.warmup)
    return s.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * t)))


def train(pools: list[list[Sample]], s: TrainSettings, progress_every: int = 50, *, stop_at_step: int | None = None,
          max_wall_s: float | None = None, init: dict | None = None) -> tuple[AppleNet, list[dict]]:
    """The EMA network after ``s.steps`` steps on balanced batches of ``pools``, and the loss history.

    With ``max_wall_s`` (a budget on a shared machine) the schedule's length is fitted to the budget at the
    end of the warm-up, whose learning rates do not depend on it: ``min(s.steps, steps that fit 90 % of the
    budget at the warm-up's pace)``; the run is then the same as one with ``steps`` set to that number
    (``history[0]["schedule_steps"]``). Training still stops when the budget is spent, and after
    ``stop_at_step`` steps (which reproduces such a stop exactly). ``init``: a state dict to start from (a
    second stage that continues a first run's network with a new schedule), else the seeded initialisation.
    """
    torch.manual_seed(s.seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(s.seed)
    net = AppleNet(s.arch)
    if init is not None:
        net.load_state_dict(init)
    ema = copy.deepcopy(net).eval()
    decay, other = [], []
    for name, p in net.named_parameters():
        (decay if p.ndim > 1 else other).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": s.weight_decay}, {"params": other, "weight_decay": 0}],
                            lr=s.lr)
    history, t0 = [], time.perf_counter()
    pools = [p for p in pools if p]
    total = s.steps
    for step in range(s.steps):
        if step == s.warmup and max_wall_s is not None:
            pace = (time.perf_counter() - t0) / step
            total = min(s.steps, step + int((0.9 * max_wall_s - (time.perf_counter() - t0)) / pace))
            log.info("%.2f s/step in the warm-up: %d steps fit 90 %% of the %.0f s budget", pace, total, max_wall_s)
        if step >= total or (stop_at_step is not None and step >= stop_at_step):
            break
        if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
            log.warning("stopping after %d of %d steps: the wall-time budget of %.0f s is spent", step, total,
                        max_wall_s)
            break
        for g in opt.param_groups:
            g["lr"] = learning_rate(step, s, total)
        b = {k: torch.from_numpy(v) for k, v in make_batch(pools, s.per_source, s.crop, rng, s.augment).items()}
        net.train()
        heat, log_ltrb = net(b["image"])
        lh, lb = focal_loss(heat, b["heat"]), giou_loss(log_ltrb, b["box"], b["weight"])
        loss = lh + s.box_weight * lb
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
        opt.step()
        _update_ema(ema, net, min(s.ema, (1 + step) / (10 + step)))
        history.append({"step": step, "heat": float(lh.detach()), "box": float(lb.detach()), "schedule_steps": total})
        if progress_every and (step + 1) % progress_every == 0:
            tail = history[-progress_every:]
            log.info("step %d/%d: heat %.3f, box %.3f, lr %.2e, %.0f s", step + 1, total,
                     np.mean([h["heat"] for h in tail]), np.mean([h["box"] for h in tail]),
                     learning_rate(step, s, total), time.perf_counter() - t0)
    return ema, history


@torch.no_grad()
def _update_ema(ema: torch.nn.Module, net: torch.nn.Module, d: float) -> None:
    for e, p in zip(ema.state_dict().values(), net.state_dict().values(), strict=True):
        if e.dtype.is_floating_point:
            e.mul_(d).add_(p.detach(), alpha=1 - d)
        else:
            e.copy_(p)


def input_shape(width: int, height: int) -> tuple[int, int]:
    """The network input ``(width, height)`` for a ``width x height`` image at gain 1: each side rounded up
    to a multiple of the deepest stride, the rest letterbox padding [px]."""
    return tuple(int(SIZE_MULTIPLE * math.ceil(v / SIZE_MULTIPLE)) for v in (width, height))


def inference_size(sample: Sample) -> tuple[int, int]:
    """The network input ``(width, height)`` at which the sample is seen at its inference scale [px]."""
    h, w = sample.image.shape[:2]
    return input_shape(round(w * sample.scale), round(h * sample.scale))


@torch.no_grad()
def predict(net: AppleNet, image: np.ndarray, size: tuple[int, int], layouts: dict | None = None, *,
            conf: float = 0.001, nms_iou: float = 0.45, max_detections: int = 1000, box_gain: float = 1.0
            ) -> Detections:
    """What the ``onnx`` backend returns for ``image`` with this network exported at input ``size`` (width,
    height): letterbox, the YOLO-layout output, decode, threshold, NMS, boxes back in image pixels."""
    layouts = {} if layouts is None else layouts
    model = layouts.setdefault(size, YoloLayout(net.eval(), *size, box_gain=box_gain).eval())
    canvas, lb = letterbox(image, size[0], input_height=size[1])
    out = model(torch.from_numpy(to_blob(canvas))).numpy()
    boxes, scores = decode_yolo(out, version="v8", class_id=0, num_classes=1, conf_threshold=conf)
    kept = finalize(Detections(boxes, scores), conf, nms_iou, max_detections)
    return Detections(lb.to_source(kept.boxes), kept.scores)


VALIDATION_FLOOR = 0.02
"""validation keeps detections down to this score for AP (eval-detect's 0.001 makes NMS of an early network's
thousands of low cells the slowest part; the curve below 0.02 adds little)"""


def box_size_ratio(net: AppleNet, samples: list[Sample], *, conf: float = 0.3, min_iou: float = 0.5) -> float:
    """Median ratio of predicted to true box side (width and height) over the detections that match a true box
    at IoU >= ``min_iou``. An IoU-trained regressor shrinks its boxes where it is unsure of the centre (a smaller
    box stays inside more often); the export divides this out, so the sizes downstream (fruit radius) are not
    biased by it."""
    from stages.common.boxes import iou_matrix

    ratios, layouts = [], {}
    for s in samples:
        d = predict(net, s.image, inference_size(s), layouts, conf=conf)
        if not len(d) or not len(s.boxes):
            continue
        i, j = np.nonzero(iou_matrix(d.boxes, s.boxes) >= min_iou)
        p, t = d.boxes[i], np.asarray(s.boxes, np.float64)[j]
        ratios += list((p[:, 2:] - p[:, :2]).ravel() / np.maximum((t[:, 2:] - t[:, :2]).ravel(), 1e-9))
    return float(np.median(ratios)) if ratios else 1.0


def validate(net: AppleNet, samples: list[Sample], *, score_threshold: float = 0.55, nms_iou: float = 0.45,
             box_gain: float = 1.0) -> dict:
    """AP50 and P/R/F1 at ``score_threshold`` per source of ``samples``, each at its inference size."""
    out, layouts = {}, {}
    for source in sorted({s.source for s in samples}):
        items = [s for s in samples if s.source == source]
        preds = [predict(net, s.image, inference_size(s), layouts, conf=VALIDATION_FLOOR, nms_iou=nms_iou,
                         box_gain=box_gain) for s in items]
        m = evaluate([(d.boxes, d.scores) for d in preds], [s.boxes for s in items], iou_threshold=0.5,
                     score_threshold=score_threshold)
        out[source] = {"images": m.images, "true_boxes": m.true_boxes, "ap50": round(m.ap, 4),
                       "precision": round(m.precision, 4), "recall": round(m.recall, 4), "f1": round(m.f1, 4),
                       "best_f1": round(m.best_f1, 4), "best_f1_threshold": round(m.best_f1_threshold, 3)}
    return out
