"""Named presets of the twin and per-call overrides (resolution, frame rate, duration).

- ``tiny``: one fruit row of five trees, both sides scanned, 256x160 at 10 fps: unit tests, seconds.
- ``demo``: four fruit rows of 10 trees (about 1,500 apples), 512x320 at 12 fps (about 1,500 frames), the
  default run. Ray casting dominates the cost (about 0.2-0.35 us per pixel and core in the canopy), so the
  resolution and frame rate are what keeps the whole recording within about two CPU-minutes, i.e. two
  minutes of wall time even when only one of the two cores is free. Apples are about 11 px wide; use
  ``with_overrides`` (or ``orchard sim --width --height --fps``) for the tracking benchmark's 1280x720.
- ``paper``: the paper's scale: four fruit rows of 150 trees (about 10,000 apples), 1920x1200 at 30 fps,
  about 29,000 frames; for benchmarks (hours to generate on a laptop-class CPU).
- ``paper-lite``: the paper's block (four fruit rows of 150 trees, about 10,000 apples) recorded with the demo's
  sensors: 512x320 at 12 fps (about 11,000 frames) and the 16-beam LiDAR, so that the whole block is generated
  in well under an hour of CPU and its pipeline cost can be compared with the demo's (``bench/e2e.py``).
"""

from __future__ import annotations

from schemas.errors import ConfigError
from sim.params import (CameraParams, LidarParams, OrchardParams, RecordingParams, SimParams, TraversalParams)


def _tiny() -> SimParams:
    return SimParams(
        name="tiny",
        orchard=OrchardParams(fruit_rows=1, trees_per_row=5, apples_per_tree=30.0, gap_trees=0,
                              fruitless_tree_probability=0.0),
        traversal=TraversalParams(lead_in_m=1.5),
        camera=CameraParams(width_px=256, height_px=160, fps=10.0),
        lidar=LidarParams(channels=8, azimuth_samples=256),
    )


def _demo() -> SimParams:
    return SimParams(
        name="demo",
        orchard=OrchardParams(fruit_rows=4, trees_per_row=10, apples_per_tree=40.0),
        camera=CameraParams(width_px=512, height_px=320, fps=12.0),
        lidar=LidarParams(channels=16, azimuth_samples=512),
    )


def _paper() -> SimParams:
    return SimParams(
        name="paper",
        orchard=OrchardParams(fruit_rows=4, trees_per_row=150, apples_per_tree=17.0),
        camera=CameraParams(width_px=1920, height_px=1200, fps=30.0),
        lidar=LidarParams(channels=32, azimuth_samples=1024),
    )


def _paper_lite() -> SimParams:
    demo, paper = _demo(), _paper()
    return SimParams(name="paper-lite", orchard=paper.orchard, camera=demo.camera, lidar=demo.lidar)


PRESETS = {"tiny": _tiny, "demo": _demo, "paper": _paper, "paper-lite": _paper_lite}
"""preset name -> factory of its parameters"""


def preset(name: str) -> SimParams:
    """The parameters of preset ``name``."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown sim preset {name!r}; presets: {', '.join(PRESETS)}") from None


def with_overrides(params: SimParams, *, width_px: int | None = None, height_px: int | None = None,
                   fps: float | None = None, max_duration_s: float | None = None) -> SimParams:
    """``params`` with the camera resolution / frame rate / recording length replaced where given.

    The horizontal field of view is kept, so focal lengths scale with the width.
    """
    cam = {k: v for k, v in (("width_px", width_px), ("height_px", height_px), ("fps", fps)) if v is not None}
    out = params
    if cam:
        out = out.model_copy(update={"camera": CameraParams(**{**out.camera.model_dump(), **cam})})
    if max_duration_s is not None:
        trav = TraversalParams(**{**out.traversal.model_dump(), "max_duration_s": max_duration_s})
        out = out.model_copy(update={"traversal": trav})
    return out


def with_recording(params: SimParams, **fields) -> SimParams:
    """``params`` recorded with the given :class:`RecordingParams` fields (recording seed, date, drive order).

    Fields given as None keep their value; with none given the parameters are returned unchanged.
    """
    given = {k: v for k, v in fields.items() if v is not None}
    if not given:
        return params
    return params.model_copy(update={"recording": RecordingParams(**{**params.recording.model_dump(), **given})})
