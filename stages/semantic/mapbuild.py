"""The semantic stage's LiDAR scans read within a bounded memory: :func:`stages.common.lidarmap.scans_to_enu`
on the whole table, the same numbers bit for bit, without its whole-table temporaries.

At the paper's block (tens of millions of returns) the one-shot read held the table's columns and the scan
transform's per-point rotation (``R[k]``, 72 bytes a return) at once. Here the scans are read and moved into
ENU a few row groups at a time (a row group holds whole scans), and the returns' intensities are kept in one
float32 column indexed by scan (``tests/test_semantic_mapbuild.py`` checks that the clouds are identical).
The voxel grid and the outlier filter that follow bound their own temporaries (:mod:`stages.common.lidarmap`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.table import TableRef
from stages.common.lidarmap import ScanCloud, scans_to_enu
from stages.common.poses import Poses

ROWS_PER_READ = 1_000_000
"""LiDAR rows read and moved into ENU at a time (whole row groups, each of whole scans) [-]"""


def enu_cloud(lidar: TableRef, poses: Poses, T_camera_lidar: np.ndarray, max_gap_ns: int, max_range_m: float
              ) -> tuple[ScanCloud, ReturnIntensity]:
    """The raw scan points in ENU (:func:`stages.common.lidarmap.scans_to_enu` on the whole table) and the
    returns' intensities, the table read about ``ROWS_PER_READ`` rows at a time."""
    total = lidar.num_rows
    xyz = np.empty((total, 3), np.float64)  # pages past the kept points are never touched
    scan_id = np.empty(total, np.int32)
    point_index = np.empty(total, np.int32)
    intensity = np.empty(total, np.float32)
    ids, first_row = [], []
    n = row = kept = dropped = 0
    for batch in _row_group_batches(lidar):
        t = lidar.read(columns=["scan_id", "stamp_ns", "x_m", "y_m", "z_m", "intensity"], row_groups=batch)
        sid = t.column("scan_id").to_numpy()
        raw = np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
        c = scans_to_enu(sid, t.column("stamp_ns").to_numpy(), raw, poses, T_camera_lidar, max_gap_ns, max_range_m)
        m = len(c.xyz)
        xyz[n:n + m] = c.xyz
        scan_id[n:n + m] = c.scan_id
        point_index[n:n + m] = c.point_index
        intensity[row:row + len(sid)] = t.column("intensity").to_numpy()
        starts = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]]) if len(sid) else np.zeros(0, np.int64)
        ids.append(sid[starts].astype(np.int64))
        first_row.append(starts + row)
        n, row, kept, dropped = n + m, row + len(sid), kept + c.scans_kept, dropped + c.scans_dropped
    return (ScanCloud(xyz[:n], scan_id[:n], point_index[:n], kept, dropped),
            ReturnIntensity(np.concatenate(ids) if ids else np.zeros(0, np.int64),
                            np.concatenate(first_row) if first_row else np.zeros(0, np.int64), intensity))


@dataclass(frozen=True)
class ReturnIntensity:
    """The intensity of every raw return: ``scan_ids (S,)`` and ``first_row (S,)`` where each scan begins in
    ``intensity (N,) float32`` (the table's order)."""

    scan_ids: np.ndarray
    first_row: np.ndarray
    intensity: np.ndarray

    def at(self, scan_id: np.ndarray, point_index: np.ndarray) -> np.ndarray:
        """Intensity ``(M,)`` of the returns ``point_index`` of scans ``scan_id``
        (:func:`stages.semantic.reflectance.representative_intensity` without the raw ``scan_id`` column)."""
        order = np.argsort(self.scan_ids, kind="stable")
        pos = order[np.searchsorted(self.scan_ids[order], np.asarray(scan_id, np.int64))]
        return self.intensity[self.first_row[pos] + np.asarray(point_index, np.int64)]


def _row_group_batches(lidar: TableRef) -> list[list[int]]:
    """Consecutive row groups of about ``ROWS_PER_READ`` rows together (at least one group each)."""
    import pyarrow.parquet as pq

    meta = pq.ParquetFile(lidar.path).metadata
    out: list[list[int]] = []
    rows = 0
    for g in range(meta.num_row_groups):
        if not out or rows >= ROWS_PER_READ:
            out.append([])
            rows = 0
        out[-1].append(g)
        rows += meta.row_group(g).num_rows
    return out
