"""Stage simulate: generate the synthetic twin's ROS bag and ground truth into the stage's work folder."""

from __future__ import annotations

import logging
from pathlib import Path

from stages.common.progress import tracked
from stages.simulate.config import SimConfig

log = logging.getLogger(__name__)


def simulate(*, config: SimConfig, workdir: Path) -> dict:
    """Write the recording into ``workdir``.

    Returns ``{"bag": <.bag file or ROS 2 bag folder>, "truth": <truth folder>}``
    (the truth layout is ``schemas.ground_truth.TRUTH_FILES``). The bag is what
    the ingest stage reads for a synthetic source. The worker count only changes
    the speed, never the bytes.
    """
    from sim import generate, preset, with_overrides, with_recording

    params = with_overrides(preset(config.preset), width_px=config.width_px, height_px=config.height_px,
                            fps=config.fps, max_duration_s=config.max_duration_s)
    # defaults (None/0/False) leave the recording the plain seed's, byte for byte
    params = with_recording(params, seed=config.recording_seed, days_after=config.days_after or None,
                            clock_shift_h=config.clock_shift_h or None, start_at_far_end=config.start_at_far_end or None,
                            reverse_rows=config.reverse_rows or None)
    with tracked("frames", unit="frame") as report:
        res = generate(params, Path(workdir), seed=config.seed, bag_format=config.bag_format,
                       workers=config.workers or None, progress=report)
    log.info("simulate: %s preset, seed %d: %d frames, %d apples", config.preset, config.seed,
             res.summary["frames"], res.summary["apples"])
    return {"bag": res.bag, "truth": res.truth}


__all__ = ["SimConfig", "simulate"]
