"""A tiny exported YOLO-shaped ONNX model with known boxes, and the frame it is scored on, for the ONNX backend.

The model emits YOLO-shaped output (v5: (1, N, 5 + nc) with objectness; v8/v9: (1, 4 + nc, N)):
fixed boxes in letterboxed network pixels, computed here by hand from the letterbox arithmetic, and
class scores read from the network input at each box centre. The frame has a pure red patch at every
true box centre, so a score survives only if the detector letterboxes, swaps BGR -> RGB and scales to
[0, 1] exactly as YOLO does; a wrong offset, gain or channel order reads black (0) or grey (0.45).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

NC = 3
APPLE = 1
"""the apple class of the test model is 1 of 3, so decoding must pick the configured column"""

# (x1, y1, x2, y2) in frame pixels, class-score scale, best class
TRUE = [((100, 100, 180, 170), 0.9), ((400, 250, 500, 370), 0.8), ((700, 380, 800, 480), 0.7),
        ((730, 400, 830, 500), 0.6)]
"""kept: the fourth overlaps the third by 70*80 / (2*100*100 - 70*80) = 0.389 <= 0.45, so NMS keeps it"""
DROPPED = [((104, 100, 184, 170), 0.85, APPLE),   # duplicate of box 0: IoU 76*70/(2*80*70 - 76*70) = 0.905
           ((300, 200, 360, 260), 0.40, APPLE),   # below conf 0.55
           ((800, 100, 860, 160), 0.95, 2)]       # best class is not the apple class


def _centre_px(box, gain, left, top):
    """Letterboxed network pixel (row, col) holding the box centre: x' = x * gain + left."""
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    return int(cy * gain + top), int(cx * gain + left)


class FakeYolo(torch.nn.Module):
    """Fixed letterboxed boxes; class scores = scale * R channel of the input at the box centre."""

    def __init__(self, xywh, scale, flat_index, layout):
        super().__init__()
        self.register_buffer("xywh", torch.tensor(xywh, dtype=torch.float32))
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))
        self.register_buffer("index", torch.tensor(flat_index, dtype=torch.int64))
        self.layout = layout

    def forward(self, x):
        red = torch.index_select(x[:, 0].reshape(-1), 0, self.index)
        cls = self.scale * red[:, None]
        if self.layout == "v5":
            obj = torch.ones_like(red)[:, None] * 0.5 + 0.5  # objectness 1.0, times the class probability
            return torch.cat([self.xywh, obj, cls], 1)[None]
        return torch.cat([self.xywh, cls], 1).T[None]


def fake_yolo_inputs(width: int, height: int, size: int = 640) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                          np.ndarray]:
    """The frame ``(height, width, 3)`` BGR with a red patch at every anchor's box centre, and the
    FakeYolo buffers for it: boxes ``xywh`` in letterboxed network pixels, class-score scales, and the
    flat network-input index of each box centre (40 padding anchors read the top-left corner)."""
    gain = min(size / width, size / height)
    iw, ih = round(width * gain), round(height * gain)
    left, top = round((size - iw) / 2 - 0.1), round((size - ih) / 2 - 0.1)
    frame = np.zeros((height, width, 3), np.uint8)
    xywh, scale, index = [], [], []
    anchors = [(b, s, APPLE) for b, s in TRUE] + DROPPED
    for box, s, best in anchors:
        x1, y1, x2, y2 = (np.array(box, float) * gain + [left, top, left, top])
        xywh.append([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1])
        row = np.zeros(NC)
        row[best] = s
        if best != APPLE:
            row[APPLE] = s * 0.9
        scale.append(row)
        r, c = _centre_px(box, gain, left, top)
        index.append(r * size + c)
        cx, cy = int((box[0] + box[2]) / 2), int((box[1] + box[3]) / 2)
        frame[cy - 8:cy + 9, cx - 8:cx + 9] = (0, 0, 255)  # BGR red
    # padding anchors: zero boxes read from the top-left corner (padding or black): score <= 0.45
    for k in range(40):
        xywh.append([5.0 + k, 5.0, 4.0, 4.0])
        scale.append(np.full(NC, 1.0))
        index.append(k)
    return frame, np.array(xywh), np.array(scale), np.array(index)


def fake_yolo_models(width: int, height: int, folder: Path) -> tuple[np.ndarray, dict[str, Path]]:
    """The frame of ``fake_yolo_inputs(width, height)`` and the FakeYolo model exported to ONNX (opset 17) in
    ``folder``, one file per output layout: ``{"v5": path, "v8": path}``."""
    frame, xywh, scale, index = fake_yolo_inputs(width, height)
    models = {}
    for layout in ("v5", "v8"):
        path = Path(folder) / f"fake_{layout}_{width}.onnx"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
            torch.onnx.export(FakeYolo(xywh, scale, index, layout), (torch.zeros(1, 3, 640, 640),), str(path),
                              dynamo=False, input_names=["images"], output_names=["output0"], opset_version=17)
        models[layout] = path
    return frame, models
