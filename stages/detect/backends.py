"""The detector interface and the registry that picks a backend by ``detect.backend``.

A backend is a class constructed from the :class:`~stages.detect.config.DetectConfig` whose
``detect(image, frame_size)`` takes a BGR uint8 frame ``(H, W, 3)`` (or the frame decoded
``reduction_for(width, height)`` times smaller, with the frame's size) and returns
:class:`~stages.detect.boxes.Detections` in the frame's pixels, already thresholded at
``conf_threshold``, NMS-filtered and capped at ``max_detections``, best first.
"""

from __future__ import annotations

import importlib
from typing import Protocol

import numpy as np

from stages.common.registry import Registry
from stages.detect.boxes import Detections
from stages.detect.config import DetectConfig


class Detector(Protocol):
    """What every backend provides."""

    def reduction_for(self, width: int, height: int) -> int:
        """The detector takes a JPEG frame of ``width x height`` [px] decoded this many times smaller (one of
        :data:`stages.common.images.JPEG_REDUCTIONS`; 1: in full)."""
        ...

    def detect(self, image: np.ndarray, frame_size: tuple[int, int] | None = None) -> Detections:
        """Detections in the pixels of the frame: ``image`` itself, or the frame of ``frame_size =
        (width, height)`` [px] that ``image`` is a reduced decode of."""
        ...


BACKENDS: Registry[tuple[str, str]] = Registry("detect.backend", "detector", {
    "color": ("stages.detect.color", "ColorDetector"),
    "onnx": ("stages.detect.onnx", "OnnxDetector"),
})
"""backend name -> (module, class); modules are imported on first use"""


def make_detector(config: DetectConfig) -> Detector:
    """The backend named by ``config.backend``, constructed from ``config``."""
    module, cls = BACKENDS.lookup(config.backend)
    return getattr(importlib.import_module(module), cls)(config)
