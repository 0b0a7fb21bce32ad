"""Configuration of the simulate stage: which synthetic recording to generate."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from stages.config import StageConfig


class SimConfig(StageConfig):
    """Synthetic twin: preset, seed, bag format and a few documented overrides of the preset."""

    preset: Literal["tiny", "demo", "paper", "paper-lite"] = "demo"
    """sim preset (sim.presets): tiny (tests), demo (the default run), paper (paper scale, benchmarks),
    paper-lite (the paper's block at the demo's resolution and frame rate, benchmarks)"""
    seed: int = Field(0, ge=0)
    """random seed; the same preset, seed and overrides give byte-identical bags"""
    bag_format: Literal["ros1", "mcap", "sqlite3"] = "ros1"
    """ROS 1 .bag file, or a ROS 2 bag folder with MCAP or sqlite3 storage"""
    width_px: int | None = Field(None, ge=16)
    """image width override; the field of view is kept, so the focal length scales [px]"""
    height_px: int | None = Field(None, ge=16)
    """image height override [px]"""
    fps: float | None = Field(None, gt=0)
    """camera frame rate override [1/s]"""
    max_duration_s: float | None = Field(None, gt=0)
    """stop the recording after this long (a partial traversal) [s]"""
    recording_seed: int | None = Field(None, ge=0)
    """seed of the drive and the sensor noise; None: ``seed``, which then fixes the orchard and the recording"""
    days_after: float = Field(0.0, ge=0)
    """record the same block (``seed`` fixes trees and fruit) this many days later: fruit grown by
    sim.params.RecordingParams.growth_mm_per_day, some dropped, leaves lost, the sun moved [days]"""
    clock_shift_h: float = 0.0
    """start this much later in the day (moves the sun) [h]"""
    start_at_far_end: bool = False
    """drive the corridors in the opposite order, starting at the block's other end"""
    reverse_rows: bool = False
    """drive every corridor the other way (the camera then faces the other neighbouring row)"""
    workers: int = Field(0, ge=0)
    """rendering processes; 0: one per CPU core, at most two (the output does not depend on it)"""
