"""Losses: CenterNet's penalty-reduced focal loss on the heatmap and a weighted GIoU loss on the boxes."""

from __future__ import annotations

import torch

from stages.detect.train.model import decode_boxes


def focal_loss(logit: torch.Tensor, target: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """Sum over cells, divided by the number of centres (cells with target 1), as in CenterNet (Zhou 2019)."""
    p = torch.sigmoid(logit).clamp(1e-4, 1 - 1e-4)
    pos = target >= 1.0 - 1e-6
    pos_loss = -((1 - p) ** alpha) * torch.log(p)
    neg_loss = -((1 - target) ** beta) * (p ** alpha) * torch.log(1 - p)
    n = pos.sum().clamp(min=1)
    return (torch.where(pos, pos_loss, neg_loss)).sum() / n


def giou_loss(log_ltrb: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``1 - GIoU`` of the predicted and target boxes ``(B, 4, h, w)``, weighted by ``weight (B, h, w)``."""
    pred = decode_boxes(log_ltrb)
    x1, y1 = torch.maximum(pred[:, 0], target[:, 0]), torch.maximum(pred[:, 1], target[:, 1])
    x2, y2 = torch.minimum(pred[:, 2], target[:, 2]), torch.minimum(pred[:, 3], target[:, 3])
    inter = (x2 - x1).clamp(min=0) * (y2 - y1).clamp(min=0)
    area_p = (pred[:, 2] - pred[:, 0]) * (pred[:, 3] - pred[:, 1])
    area_t = (target[:, 2] - target[:, 0]) * (target[:, 3] - target[:, 1])
    union = area_p + area_t - inter + 1e-6
    ex1, ey1 = torch.minimum(pred[:, 0], target[:, 0]), torch.minimum(pred[:, 1], target[:, 1])
    ex2, ey2 = torch.maximum(pred[:, 2], target[:, 2]), torch.maximum(pred[:, 3], target[:, 3])
    hull = (ex2 - ex1) * (ey2 - ey1) + 1e-6
    giou = inter / union - (hull - union) / hull
    return ((1 - giou) * weight).sum() / weight.sum().clamp(min=1e-6)
