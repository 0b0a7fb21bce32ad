"""Backend ``onnx``: a user-supplied semantic segmentation model (one score map per output channel).

The frame is resized to ``input_size``, converted BGR -> RGB, scaled to [0, 1] as NCHW float32 (the ONNX
detector's convention), run, and the ``(1, C, h, w)`` output is resized back; each channel scores the class
``class_map[channel]``, the pixel takes the best, and its confidence is the channel's softmax probability.
"""

from __future__ import annotations

import numpy as np

from schemas.semantic import MapClass
from stages.common.onnxmodel import load_runner
from stages.semantic.config import OnnxSegmenterConfig
from stages.semantic.masks import Masks


class OnnxSegmenter:
    """``segment(image_bgr) -> Masks`` by an ONNX model."""

    def __init__(self, config: OnnxSegmenterConfig):
        self.c = config
        self.run = load_runner(config.model_path, config.runtime, config.threads, "semantic.segmenter.onnx")
        if any(k not in MapClass.__members__.values() for k in config.class_map):
            raise ValueError(f"semantic.segmenter.onnx.class_map {config.class_map}: classes are 0-3")

    def segment(self, image: np.ndarray) -> Masks:
        import cv2

        h, w = image.shape[:2]
        x = cv2.resize(image, tuple(self.c.input_size), interpolation=cv2.INTER_LINEAR)[..., ::-1]
        blob = np.ascontiguousarray(x.transpose(2, 0, 1), np.float32)[None] / np.float32(255.0)
        out = np.asarray(self.run(blob), np.float32)
        out = out.reshape(out.shape[-3:]) if out.ndim >= 3 else out
        if len(out) != len(self.c.class_map):
            raise ValueError(f"{self.run.where}: the model has {len(out)} output channels, "
                             f"semantic.segmenter.onnx.class_map names {len(self.c.class_map)}")
        e = np.exp(out - out.max(0, keepdims=True))
        p = e / e.sum(0, keepdims=True)
        best = p.argmax(0)
        conf = np.take_along_axis(p, best[None], 0)[0]
        cls = np.asarray(self.c.class_map, np.int8)[best]
        cls = cv2.resize(cls, (w, h), interpolation=cv2.INTER_NEAREST)
        conf = cv2.resize(conf, (w, h), interpolation=cv2.INTER_LINEAR)
        return Masks(cls.astype(np.int8), conf.astype(np.float32))
