"""Training of the branch mixer on twin tokens with truth targets (torch; called by ``orchard train-branches``).

Each step draws ``batch`` windows of ``arch.window`` consecutive Morton-ordered tokens from the training twins
(a twin with probability proportional to its token count, the start uniform), gives each window its own scale
order (as :func:`stages.branches.mixer_model.predict` does) and minimises

    L = BCE(branch logit, wood) + w_r SmoothL1(log r - log r_true) + w_o SmoothL1((o - o_true) / OFFSET_SCALE_M)

with the radius and offset terms over the true wood tokens only (paper 000 Eq. 15 without the topology and
clearance terms: the clearance is computed from the capsules, not regressed). AdamW with a cosine decay;
everything seeded, one thread, so a seed gives the same weights on this machine.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import torch
from torch.nn import functional as F

from stages.branches.mixer_model import (
    OFFSET_SCALE_M,
    BranchMixer,
    MixerArch,
    predict,
    window_scale_order,
)
from stages.branches.mixer_settings import TrainSettings

log = logging.getLogger(__name__)


def _window(ts, start: int, W: int) -> tuple[np.ndarray, ...]:
    s = slice(start, start + W)
    perm, inv = window_scale_order(ts.score[s])
    return ts.feats[s], perm, inv, ts.conf[s], ts.wood[s], ts.radius_m[s], ts.offset_m[s]


def _batch(sets: list, rng: np.random.Generator, batch: int, W: int) -> list[torch.Tensor]:
    """``batch`` windows; every set must hold at least ``W`` tokens (the twins hold about 6,500)."""
    sizes = np.array([len(t.wood) for t in sets], np.float64)
    picks = rng.choice(len(sets), size=batch, p=sizes / sizes.sum())
    rows = [_window(sets[k], int(rng.integers(0, max(len(sets[k].wood) - W, 0) + 1)), W) for k in picks]
    n = min(len(r[0]) for r in rows)
    return [torch.from_numpy(np.stack([r[i][:n] for r in rows])) for i in range(7)]


def losses(model: BranchMixer, batch: list[torch.Tensor], settings: TrainSettings) -> tuple[torch.Tensor, dict]:
    f, perm, inv, q, wood, radius, offset = batch
    logit, logr, off = model(f.float(), perm, inv, q.float())
    bce = F.binary_cross_entropy_with_logits(logit, wood.float())
    has = torch.isfinite(radius)
    zero = logit.sum() * 0
    rad = F.smooth_l1_loss(logr[has], torch.log(radius[has].float())) if has.any() else zero
    off_l = F.smooth_l1_loss(off[has] / OFFSET_SCALE_M, offset[has].float() / OFFSET_SCALE_M) if has.any() else zero
    total = bce + settings.radius_weight * rad + settings.offset_weight * off_l
    return total, {"bce": float(bce.detach()), "radius": float(rad.detach()), "offset": float(off_l.detach())}


def train(sets: list, arch: MixerArch, settings: TrainSettings) -> tuple[BranchMixer, list[dict]]:
    """The mixer trained on the token sets ``sets`` (:class:`pipeline.branch_twins.TokenSet`); the loss history."""
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    model = BranchMixer(arch)
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(k / max(settings.steps, 1), 1.0))))
    hist = []
    t0 = time.perf_counter()
    model.train()
    for step in range(settings.steps):
        b = _batch(sets, rng, settings.batch, arch.window)
        loss, parts = losses(model, b, settings)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        hist.append(parts)
        if step % 25 == 0 or step == settings.steps - 1:
            log.info("step %d/%d: bce %.4f radius %.4f offset %.4f (%.0f s)", step, settings.steps, parts["bce"],
                     parts["radius"], parts["offset"], time.perf_counter() - t0)
    return model.eval(), hist


def evaluate(model: BranchMixer, sets: list) -> dict:
    """Token-level scores of the mixer on whole twins: accuracy, wood precision/recall at 0.5, offset MAE [mm]."""
    tp = fp = fn = n = ok = 0
    err, zero = [], []
    for ts in sets:
        prob, _, off = predict(model, ts.feats, ts.score, ts.conf)
        pred, wood = prob >= 0.5, ts.wood >= 0.5
        tp += int((pred & wood).sum())
        fp += int((pred & ~wood).sum())
        fn += int((~pred & wood).sum())
        ok += int((pred == wood).sum())
        n += len(wood)
        has = np.isfinite(ts.offset_m[:, 0])
        err.append(np.linalg.norm(off[has] - ts.offset_m[has], axis=1))
        zero.append(np.linalg.norm(ts.offset_m[has], axis=1))
    e, z = np.concatenate(err), np.concatenate(zero)
    return {"tokens": n, "accuracy": round(ok / max(n, 1), 4), "precision": round(tp / max(tp + fp, 1), 4),
            "recall": round(tp / max(tp + fn, 1), 4), "offset_error_mm": round(float(1000 * e.mean()), 2),
            "offset_error_without_vote_mm": round(float(1000 * z.mean()), 2)}


__all__ = ["TrainSettings", "evaluate", "losses", "train"]
