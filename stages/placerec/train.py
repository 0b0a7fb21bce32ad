"""Training a learned place descriptor (paper 001, sec. III-D): multi-level Top-k lazy triplet loss plus the
segment-level consistency NLL, AdamW, random yaw, a fixed number of points per scan.

A batch is ``places`` anchors of one orchard and, for each, the nearest scan of another recording (date)
of the same orchard within ``positive_m`` (its positive). Every other scan of the batch that is not the
same place (within ``same_place_m`` and in the same segment, the evaluation's notion of a correct match)
is a negative of the anchor; the loss takes the mean distance to the ``top_k`` hardest (Eq. 9), on the
fused descriptor and, halved, on the mean and covariance descriptors (Eq. 10). A small MLP classifies each
descriptor's segment (NLL, Eq. 11); the total is ``alpha * L_T + (1 - alpha) * L_S`` (Eq. 8).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from stages.placerec.learned import build_model, prepare

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainingSet:
    """Scans with their truth: orchard, recording (date), ENU position and segment class (-1: a turn)."""

    points: list[np.ndarray]
    xy: np.ndarray
    segment: np.ndarray
    orchard: np.ndarray
    recording: np.ndarray


@dataclass(frozen=True)
class TrainSettings:
    """The paper's settings unless noted."""

    steps: int = 2000
    """optimiser steps, the learning rate cosine-annealed to 0 over them (the paper: 50 epochs with early
    stopping on a GPU; here a CPU budget) [count]"""
    places: int = 8
    """anchors per batch (each with its positive: 2x scans per batch) [count]"""
    points: int = 4096
    """points per scan (the paper's 10k is for a denser LiDAR: a 16-beam twin scan holds ~5,000) [count]"""
    lr: float = 1e-3
    """AdamW's initial learning rate (10x the paper's 1e-4: a 2,000-step CPU budget, not 50 epochs)"""
    weight_decay: float = 5e-4
    margin: float = 0.5
    top_k: int = 5
    alpha: float = 0.5
    positive_m: float = 2.0
    """anchor-positive radius [m]"""
    same_place_m: float = 10.0
    """scans within this and in the same segment are never negatives [m]"""
    max_range_m: float = 20.0
    """points beyond this horizontal range are dropped; the rest are scaled by it [m]"""
    seed: int = 0
    arch: dict = field(default_factory=lambda: {"channels": 32, "dim": 128, "hidden": 16})


def _yaw(p: np.ndarray, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    out = p.copy()
    out[:, 0], out[:, 1] = c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]
    return out


def _positives(data: TrainingSet, radius_m: float) -> np.ndarray:
    """For each scan, the nearest scan of another recording of its orchard within ``radius_m`` (-1: none)."""
    from scipy.spatial import cKDTree

    pos = np.full(len(data.xy), -1, np.int64)
    for o in np.unique(data.orchard):
        for r in np.unique(data.recording[data.orchard == o]):
            mine = np.flatnonzero((data.orchard == o) & (data.recording == r))
            other = np.flatnonzero((data.orchard == o) & (data.recording != r))
            if not len(other):
                continue
            d, j = cKDTree(data.xy[other]).query(data.xy[mine])
            ok = d <= radius_m
            pos[mine[ok]] = other[j[ok]]
    return pos


def top_k_triplet(D, anchors, positives, negative_mask, margin: float, k: int):
    """Eq. 9 averaged over the anchors: ``max(0, d(A, P) - mean of the k smallest d(A, N) + m)``.

    An anchor with fewer than ``k`` negatives in the batch averages those it has; one with none is left out.
    """
    import torch

    d = torch.cdist(D[anchors], D)  # (A, B)
    d_ap = d[torch.arange(len(anchors)), positives]
    d_neg = torch.where(negative_mask, d, torch.full_like(d, float("inf")))
    kk = min(k, d.shape[1])
    near = torch.topk(d_neg, kk, dim=1, largest=False).values
    finite = torch.isfinite(near)
    count = finite.sum(1)
    hardest = torch.where(finite, near, torch.zeros_like(near)).sum(1) / count.clamp(min=1)
    has = count > 0
    if not bool(has.any()):
        return D.sum() * 0.0
    return torch.relu(d_ap - hardest + margin)[has].mean()


def train(kind: str, data: TrainingSet, s: TrainSettings = TrainSettings()):
    """Train ``kind`` (scdce3d or mean_pool) on ``data``; returns the model (eval mode) and the loss history."""
    import torch

    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    model = build_model(kind, **s.arch)
    classes = int(data.segment.max()) + 1
    head = torch.nn.Sequential(torch.nn.Linear(s.arch["dim"], 64), torch.nn.ReLU(), torch.nn.Linear(64, classes))
    opt = torch.optim.AdamW(list(model.parameters()) + list(head.parameters()), lr=s.lr, weight_decay=s.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(s.steps, 1))  # lr -> 0 over the budget
    pos = _positives(data, s.positive_m)
    usable = np.flatnonzero((pos >= 0) & (data.segment >= 0))
    by_orchard = {o: usable[data.orchard[usable] == o] for o in np.unique(data.orchard[usable])}
    orchards = sorted(by_orchard)
    history = []
    t0 = time.perf_counter()
    model.train()
    for step in range(s.steps):
        pool = by_orchard[orchards[step % len(orchards)]]
        a = rng.choice(pool, min(s.places, len(pool)), replace=False)
        idx = np.concatenate([a, pos[a]])
        x = np.stack([prepare(_yaw(data.points[i], rng.uniform(0, 2 * np.pi)), s.points, s.max_range_m, rng)
                      for i in idx])
        outs = model(torch.from_numpy(x))
        n = len(a)
        xy, seg = data.xy[idx], data.segment[idx]
        same = (np.linalg.norm(xy[:n, None] - xy[None], axis=-1) <= s.same_place_m) & (seg[:n, None] == seg[None])
        neg = torch.from_numpy(~same)
        anchors, positives = torch.arange(n), torch.arange(n, 2 * n)
        levels = [1.0] if len(outs) == 1 else [1.0, 0.5, 0.5]  # Eq. 10: D, then D_mean and D_cov halved
        l_t = 0.5 * sum(w * top_k_triplet(D, anchors, positives, neg, s.margin, s.top_k) for w, D in zip(levels, outs))
        if len(outs) == 1:
            l_t = 2 * l_t  # the baseline has the fused descriptor only: L_T = L_tri(D)
        # a positive can lie in a turn (segment -1): no segment label, left out of the NLL
        l_s = torch.nn.functional.nll_loss(torch.log_softmax(head(outs[0]), 1), torch.from_numpy(seg).long(),
                                           ignore_index=-1)
        loss = s.alpha * l_t + (1 - s.alpha) * l_s
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        history.append((float(l_t.detach()), float(l_s.detach())))
        if step % 25 == 0 or step + 1 == s.steps:
            lt, ls = np.mean(history[-25:], axis=0)
            log.info("train %s: step %d/%d, triplet %.3f, segment NLL %.3f, %.0f s", kind, step + 1, s.steps, lt, ls,
                     time.perf_counter() - t0)
    return model.eval(), history
