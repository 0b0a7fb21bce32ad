"""Decoding the raw output tensor of a YOLO ONNX export into boxes and scores of one class.

Layouts (one image, batch dimension first):

- **v5**: ``(1, N, 5 + nc)``, per anchor ``cx, cy, w, h, objectness, p_0 .. p_{nc-1}``; the score of
  class ``c`` is ``objectness * p_c``.
- **v8 / v9**: ``(1, 4 + nc, N)``, per anchor ``cx, cy, w, h, p_0 .. p_{nc-1}`` (no objectness); the
  score of class ``c`` is ``p_c``.

An anchor counts for class ``c`` only when ``c`` is its best class (the reference YOLO NMS with
``multi_label`` off), so a COCO model's "orange" anchor never becomes an apple.

Box centres and sizes are in pixels of the letterboxed network input. With ``version="auto"`` the
layout follows from the shape: the attribute axis is the short one (a 640 input has thousands of
anchors); when ``num_classes`` is known the attribute count (``4 + nc`` or ``5 + nc``) decides.
"""

from __future__ import annotations

import numpy as np

from schemas.errors import ConfigError, StageError


def output_layout(shape: tuple[int, ...], version: str, num_classes: int | None, where: str) -> tuple[str, int]:
    """``("v5" | "v8", nc)`` of an output of ``shape``; errors name ``where`` (the model file)."""
    dims = tuple(int(d) for d in shape)
    if len(dims) == 3 and dims[0] == 1:
        dims = dims[1:]
    if len(dims) != 2:
        raise StageError(f"{where}: YOLO output has shape {tuple(shape)}, expected (1, N, 5 + nc) or (1, 4 + nc, N)")
    a, b = dims
    if version == "v5":
        layout, attrs = "v5", b
    elif version in ("v8", "v9"):
        layout, attrs = "v8", a
    elif num_classes is not None:
        fits = [(lay, n) for lay, n in (("v8", a), ("v5", b)) if n - (5 if lay == "v5" else 4) == num_classes]
        if not fits:
            raise ConfigError(f"{where}: output shape {tuple(shape)} fits neither (1, 4 + {num_classes}, N) nor "
                              f"(1, N, 5 + {num_classes}); check detect.onnx.num_classes / yolo_version")
        layout, attrs = fits[0]
    else:
        layout, attrs = ("v8", a) if a < b else ("v5", b)
    nc = attrs - (5 if layout == "v5" else 4)
    if nc < 1 or (num_classes is not None and nc != num_classes):
        raise ConfigError(f"{where}: output shape {tuple(shape)} read as YOLO {layout} gives {nc} classes"
                          + (f", config says {num_classes}" if num_classes is not None else ""))
    return layout, nc


def decode_yolo(output: np.ndarray, *, version: str, class_id: int, num_classes: int | None,
                conf_threshold: float, where: str = "model") -> tuple[np.ndarray, np.ndarray]:
    """Boxes ``(K, 4)`` ``x1, y1, x2, y2`` [network px] and scores ``(K,)`` of ``class_id``, score >= threshold."""
    out = np.asarray(output, np.float32)
    layout, nc = output_layout(out.shape, version, num_classes, where)
    if class_id >= nc:
        raise ConfigError(f"{where}: detect.onnx.class_id = {class_id} but the model has {nc} classes")
    rows = out.reshape(out.shape[-2:])
    rows = rows.T if layout == "v8" else rows
    probs = rows[:, 5:] * rows[:, 4:5] if layout == "v5" else rows[:, 4:]
    score = probs[:, class_id]
    # an anchor belongs to its best class, as in the YOLO reference NMS (multi_label off)
    keep = (score >= conf_threshold) & (np.argmax(probs, 1) == class_id)
    cx, cy, w, h = rows[keep, 0], rows[keep, 1], rows[keep, 2], rows[keep, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)
    return boxes.astype(np.float64), score[keep].astype(np.float32)
