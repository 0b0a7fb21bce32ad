"""TUM trajectory deliverables ``trajectory_fused.tum`` and ``trajectory_refined.tum`` for evo and similar tools.

One line per frame: ``timestamp tx ty tz qx qy qz qw`` with the stamp in seconds (the frames' header stamps,
UTC epoch), the camera centre in the run's local ENU frame [m] and the camera-to-ENU orientation as a
Hamilton quaternion (x, y, z, w), the format of the TUM RGB-D benchmark that ``evo_traj tum`` reads.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa

from stages.export.base import ExportBundle

log = logging.getLogger(__name__)

COLUMNS = ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")


def write_tum(poses: pa.Table | None, path: Path) -> int:
    """Write ``poses`` (stamp_ns, ENU position, quaternion) in stamp order, finite rows only; the line count.

    ``None`` (a bundle built without pose tables) writes the header only."""
    if poses is None:
        poses = pa.table({c: pa.array([], pa.float64()) for c in COLUMNS}).append_column(
            "stamp_ns", pa.array([], pa.int64()))
    p = poses.sort_by("stamp_ns")
    t = p.column("stamp_ns").to_numpy().astype(np.int64)
    v = np.stack([p.column(c).to_numpy().astype(float) for c in COLUMNS], axis=1) if p.num_rows else np.zeros((0, 7))
    keep = np.isfinite(v).all(axis=1)
    # the stamp as seconds with nanosecond digits, written from the integer (a float64 keeps only ~0.2 us)
    lines = [f"{s // 1_000_000_000}.{s % 1_000_000_000:09d} " + " ".join(f"{x:.9f}" for x in row)
             for s, row in zip(t[keep], v[keep])]
    Path(path).write_text("# timestamp[s] tx ty tz[m, local ENU] qx qy qz qw (camera to ENU)\n"
                          + "".join(line + "\n" for line in lines))
    return len(lines)


class TumExporter:
    """A TUM trajectory file of one of the bundle's pose tables."""

    def __init__(self, filename: str, poses: str):
        self.filename = filename
        self._poses = poses  # "frame_poses" (GNSS-VIO, fused) or "poses_refined"

    def write(self, bundle: ExportBundle, path: Path) -> Path:
        n = write_tum(getattr(bundle, self._poses), path)
        log.info("export: wrote %s (%d poses)", Path(path).name, n)
        return Path(path)
