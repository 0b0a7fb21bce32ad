"""The network: a small ReLU/BatchNorm backbone to stride 16, a top-down merge to stride 4, one head.

Per stride-4 cell the head gives a centre-heatmap logit (apple centre in this cell) and four log-distances
``l, t, r, b`` from the cell centre to the box edges, in units of the stride. The op set (Conv, BatchNorm,
ReLU, Upsample nearest, Add, Exp, Sigmoid, Concat, Reshape) is one that OpenCV DNN and onnxruntime both read.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from stages.detect.train.settings import Arch

STRIDE = 4
"""output stride of the head [input px per cell]"""
MAX_LOG_DISTANCE = 6.0
"""log-distances are clamped here (e^6 = 403 cells: far beyond any apple) so exp never overflows"""


def conv_bn(cin: int, cout: int, k: int = 3, stride: int = 1, act: bool = True) -> nn.Sequential:
    """Conv (no bias) + BatchNorm (+ ReLU)."""
    layers = [nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), nn.BatchNorm2d(cout)]
    return nn.Sequential(*layers, nn.ReLU(inplace=True)) if act else nn.Sequential(*layers)


class Residual(nn.Module):
    """Two 3x3 conv-BN layers with an identity shortcut (a ResNet basic block)."""

    def __init__(self, c: int):
        super().__init__()
        self.a, self.b = conv_bn(c, c), conv_bn(c, c, act=False)

    def forward(self, x):
        return F.relu(x + self.b(self.a(x)))


class AppleNet(nn.Module):
    """``forward(x) -> (heat_logit (B, 1, H/4, W/4), log_ltrb (B, 4, H/4, W/4))`` for an RGB ``[0, 1]`` input."""

    def __init__(self, arch: Arch | None = None):
        super().__init__()
        a = arch if arch is not None else Arch()
        self.arch = a
        self.s4 = nn.Sequential(conv_bn(3, a.stem, stride=2), conv_bn(a.stem, a.s4, stride=2))
        self.s8 = nn.Sequential(conv_bn(a.s4, a.s8, stride=2), *(Residual(a.s8) for _ in range(a.s8_blocks)))
        self.s16 = nn.Sequential(conv_bn(a.s8, a.s16, stride=2), *(Residual(a.s16) for _ in range(a.s16_blocks)))
        self.lat16, self.lat8, self.lat4 = (conv_bn(c, a.neck, 1) for c in (a.s16, a.s8, a.s4))
        self.merge8, self.merge4 = conv_bn(a.neck, a.neck), conv_bn(a.neck, a.neck)
        self.head = conv_bn(a.neck, a.neck)
        self.heat = nn.Conv2d(a.neck, 1, 1)
        self.box = nn.Conv2d(a.neck, 4, 1)
        # the focal-loss prior: every cell starts at p = 0.01 so the many background cells do not swamp it
        nn.init.constant_(self.heat.bias, -4.6)
        nn.init.constant_(self.box.bias, 1.0)

    def forward(self, x):
        f4 = self.s4(x)
        f8 = self.s8(f4)
        f16 = self.s16(f8)
        p8 = self.merge8(self.lat8(f8) + F.interpolate(self.lat16(f16), scale_factor=2.0, mode="nearest"))
        p4 = self.merge4(self.lat4(f4) + F.interpolate(p8, scale_factor=2.0, mode="nearest"))
        h = self.head(p4)
        return self.heat(h), self.box(h).clamp(max=MAX_LOG_DISTANCE)


def parameter_count(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def cell_centres(height: int, width: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(gx, gy)`` each ``(H/4, W/4)``: the input-pixel centres of the stride-4 cells."""
    ys = (torch.arange(height // STRIDE, dtype=torch.float32, device=device) + 0.5) * STRIDE
    xs = (torch.arange(width // STRIDE, dtype=torch.float32, device=device) + 0.5) * STRIDE
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return gx, gy


def decode_boxes(log_ltrb: torch.Tensor) -> torch.Tensor:
    """``(B, 4, h, w)`` log-distances -> ``(B, 4, h, w)`` boxes ``x1, y1, x2, y2`` [input px]."""
    gx, gy = cell_centres(log_ltrb.shape[2] * STRIDE, log_ltrb.shape[3] * STRIDE, log_ltrb.device)
    d = torch.exp(log_ltrb) * STRIDE
    return torch.stack([gx - d[:, 0], gy - d[:, 1], gx + d[:, 2], gy + d[:, 3]], 1)


class YoloLayout(nn.Module):
    """The trained network with its output in the YOLOv8 layout ``(1, 4 + 1, N)``: ``cx, cy, w, h`` [input px]
    and the apple score (sigmoid of the heatmap), one column per stride-4 cell, for a fixed ``width x height``
    input (``height`` defaults to ``width``). ``box_gain`` scales every box's width and height about its centre
    (the size calibration measured on the validation split, :func:`stages.detect.train.train.box_size_ratio`)."""

    def __init__(self, net: AppleNet, width: int, height: int | None = None, box_gain: float = 1.0):
        super().__init__()
        self.net = net
        self.box_gain = float(box_gain)
        gx, gy = cell_centres(width if height is None else height, width)
        self.register_buffer("centre", torch.stack([gx.reshape(-1), gy.reshape(-1)])[None])  # (1, 2, N)

    def forward(self, x):
        heat, log_ltrb = self.net(x)
        d = torch.exp(log_ltrb.flatten(2)) * STRIDE                     # (1, 4, N): l, t, r, b [px]
        lt, rb = d[:, 0:2], d[:, 2:4]
        xy = self.centre + (rb - lt) * 0.5
        return torch.cat([xy, (lt + rb) * self.box_gain, torch.sigmoid(heat.flatten(2))], 1)
