"""What every exporter receives and the interface it implements.

An exporter turns the :class:`ExportBundle` (the yield tables, the two
trajectories, the tracks and the run's frames) into one deliverable file.
Exporters are registered in :data:`stages.export.registry.EXPORTERS` under the
name of the stage output they produce.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import pyarrow as pa

from schemas.reports.yield_summary import YieldSummary
from stages.common.frames import RunFrames
from stages.export.config import ExportConfig


@dataclass(frozen=True)
class ExportBundle:
    """Inputs of the exporters.

    ``apples``/``grid``/``rows``/``trees``: the yield tables (:mod:`schemas.yieldmap`);
    ``trajectory_fused_enu``/``trajectory_refined_enu``: camera centres ``(M, 3)`` ENU [m]
    in frame order; ``tracks``: the tracker's table (:data:`schemas.perception.TRACKS`);
    ``summary``: ``yield_summary.json`` (typed); ``frames``: origin and projected CRS;
    ``frame_poses``/``poses_refined``: the two pose tables (stamps and orientations, for TUM files);
    ``camera``: the intrinsics table (image size, for the MOT ``seqinfo.ini``); ``run_name``: the run.
    """

    apples: pa.Table
    grid: pa.Table
    rows: pa.Table
    trees: pa.Table
    trajectory_fused_enu: np.ndarray
    trajectory_refined_enu: np.ndarray
    tracks: pa.Table
    summary: YieldSummary
    frames: RunFrames
    config: ExportConfig
    frame_poses: pa.Table | None = None
    poses_refined: pa.Table | None = None
    camera: pa.Table | None = None
    run_name: str = ""
    size_grades: pa.Table | None = None
    """the yield stage's size-grade distribution (block and per row), when it provides one"""


class Exporter(Protocol):
    """Writes one deliverable."""

    filename: str
    """file name of the deliverable (the name it gets in reports/<RUN>/)"""

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        """Write the deliverable to ``path`` and return it."""
        ...
