"""Per-pixel 2D evidence of one frame, and the segmenters' common interface and registry."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from schemas.errors import UnknownChoiceError
from stages.semantic.config import SegmenterConfig


@dataclass(frozen=True)
class Masks:
    """``cls (H, W) int8``: :class:`schemas.semantic.MapClass` per pixel (GROUND reads as background);
    ``confidence (H, W) float32`` in [0, 1]."""

    cls: np.ndarray
    confidence: np.ndarray


class Segmenter(Protocol):
    def segment(self, image_bgr: np.ndarray) -> Masks: ...


def make_segmenter(config: SegmenterConfig) -> Segmenter:
    """The segmenter named by ``semantic.segmenter.backend``."""
    if config.backend == "color":
        from stages.semantic.segment_color import ColorSegmenter

        return ColorSegmenter(config.color)
    if config.backend == "onnx":
        from stages.semantic.segment_onnx import OnnxSegmenter

        return OnnxSegmenter(config.onnx)
    raise UnknownChoiceError(f"semantic.segmenter.backend {config.backend!r}: use color or onnx")
