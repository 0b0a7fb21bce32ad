"""The detector interface and the registry that picks a backend by ``detect.backend``.

A backend is a class constructed from the :class:`~stages.detect.config.DetectConfig` whose
``detect(image)`` takes a BGR uint8 frame ``(H, W, 3)`` and returns
:class:`~stages.detect.boxes.Detections` in that frame's pixels, already thresholded at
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

    def detect(self, image: np.ndarray) -> Detections: ...


BACKENDS: Registry[tuple[str, str]] = Registry("detect.backend", "detector", {
    "color": ("stages.detect.color", "ColorDetector"),
    "onnx": ("stages.detect.onnx", "OnnxDetector"),
})
"""backend name -> (module, class); modules are imported on first use"""


def make_detector(config: DetectConfig) -> Detector:
    """The backend named by ``config.backend``, constructed from ``config``."""
    module, cls = BACKENDS.lookup(config.backend)
    return getattr(importlib.import_module(module), cls)(config)
