"""The synthetic orchard twin: a deterministic orchard, traversal and sensor suite written as a ROS bag + truth.

``generate(preset("demo"), out_dir, seed=0)`` writes the bag that the ingest
stage reads like field data, and beside it a truth folder whose layout and
schemas are in :mod:`schemas.ground_truth`. This package imports only
:mod:`schemas` from the project. The names below load their modules on first
use, so ``import sim.presets`` (the CLI's argument parser) stays light.
"""

from __future__ import annotations

import importlib
import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())

_EXPORTS = {"generate": "sim.recording", "SimResult": "sim.recording", "SimParams": "sim.params",
            "BagFormat": "sim.params", "PRESETS": "sim.presets", "preset": "sim.presets",
            "with_overrides": "sim.presets", "with_recording": "sim.presets", "RecordingParams": "sim.params"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'sim' has no attribute {name!r}")
