"""Export to ONNX: BatchNorm folded into the convolutions, the YOLOv8 output layout ``(1, 5, N)``, a fixed
input ``(1, 3, H, W)`` named ``images`` (the ``onnx`` backend's ``detect.onnx.input_size`` W and
``input_height`` H)."""

from __future__ import annotations

import copy
import hashlib
import warnings
from pathlib import Path

import torch
from torch import nn

from stages.detect.train.model import AppleNet, YoloLayout

OPSET = 17


def fold_batchnorm(net: AppleNet) -> AppleNet:
    """A copy of the eval-mode network with every Conv -> BatchNorm pair fused into one biased Conv."""
    net = copy.deepcopy(net).eval()
    for module in list(net.modules()):
        if isinstance(module, nn.Sequential) and len(module) >= 2 and isinstance(module[0], nn.Conv2d) \
                and isinstance(module[1], nn.BatchNorm2d):
            conv, bn = module[0], module[1]
            scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
            fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
                              bias=True)
            with torch.no_grad():
                fused.weight.copy_(conv.weight * scale[:, None, None, None])
                base = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
                fused.bias.copy_((base - bn.running_mean) * scale + bn.bias)
            module[0], module[1] = fused, nn.Identity()
    return net


def export_onnx(net: AppleNet, width: int, height: int, path: Path, box_gain: float = 1.0) -> str:
    """Write the network for a ``width x height`` input (boxes scaled by ``box_gain``) to ``path``; returns the
    file's sha256."""
    model = YoloLayout(fold_batchnorm(net), width, height, box_gain).eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (torch.zeros(1, 3, height, width),), str(path), dynamo=False, opset_version=OPSET,
                          input_names=["images"], output_names=["output0"], do_constant_folding=True)
    return sha256(path)


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
