"""The semantic stage's LiDAR map built within a bounded memory: the steps of :mod:`stages.common.lidarmap`, the
same numbers bit for bit, without their whole-cloud temporaries.

At the paper's block (tens of millions of returns) the one-shot steps held several times the cloud at once:
the scan transform's per-point rotation (``R[k]``, 72 bytes a return), the voxel grid's ``(N, 3)`` cell
indices and sorted copy of the cloud, and the outlier filter's ``(M, k)`` distances and neighbour indices of
every map point (320 bytes a point at ``k = 20``). Here the scans are read and moved into ENU a few row
groups at a time (a row group holds whole scans), the grid keys are built one axis at a time and the cloud is
gathered one axis at a time, and the neighbour search runs in blocks of points whose mean distances alone are
kept. Each step computes every value with the same operations in the same order as the common step it stands
for (``tests/test_semantic_mapbuild.py`` checks that the maps are identical).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.table import TableRef
from stages.common.lidarmap import LidarMap, ScanCloud, scans_to_enu
from stages.common.poses import Poses

ROWS_PER_READ = 1_000_000
"""LiDAR rows read and moved into ENU at a time (whole row groups, each of whole scans) [-]"""
QUERY_BLOCK = 262_144
"""map points per block of the outlier filter's neighbour search [-]"""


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


def voxel_grid(cloud: ScanCloud, voxel_m: float) -> LidarMap:
    """:func:`stages.common.lidarmap.voxel_grid`, built one axis at a time; ``scan_id`` and ``point_index`` stay
    int32 (the table's type)."""
    if not len(cloud.xyz):
        z = np.zeros(0, np.int64)
        return LidarMap(np.zeros((0, 3)), z, z, z, 0, 0)
    lo = cloud.xyz.min(0)
    key = np.zeros(len(cloud.xyz), np.int64)
    for axis, shift in ((0, 42), (1, 21), (2, 0)):  # 21 bits per axis, as the common grid's key
        key |= np.floor((cloud.xyz[:, axis] - lo[axis]) / voxel_m).astype(np.int64) << shift
    order = np.argsort(key, kind="stable")
    ks = key[order]
    del key
    first = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    del ks
    n = np.diff(np.r_[first, len(order)])
    mean = np.empty((len(first), 3), np.float64)
    for axis in range(3):  # the per-voxel sums of np.add.reduceat, one axis at a time (each column its own sum)
        mean[:, axis] = np.add.reduceat(cloud.xyz[order, axis], first) / n
    rep = order[first]
    return LidarMap(mean, n.astype(np.int64), cloud.scan_id[rep], cloud.point_index[rep], len(cloud.xyz), 0)


def remove_outliers(m: LidarMap, neighbours: int, std_ratio: float) -> LidarMap:
    """:func:`stages.common.lidarmap.remove_outliers`, the neighbour search in blocks of ``QUERY_BLOCK`` points
    that keep only their mean distances (the distances are exact whatever the tree's layout, so the tree is
    built by the faster sliding-midpoint rule)."""
    from scipy.spatial import cKDTree

    k = int(neighbours)
    if len(m.xyz) <= k:
        return m
    tree = cKDTree(m.xyz, balanced_tree=False, compact_nodes=False)
    mean = np.empty(len(m.xyz), np.float64)
    for a in range(0, len(m.xyz), QUERY_BLOCK):
        dist, _ = tree.query(m.xyz[a:a + QUERY_BLOCK], k=k, workers=-1)
        mean[a:a + len(dist)] = dist.reshape(len(dist), -1).mean(1)
    del tree
    mask = mean < mean.mean() + float(std_ratio) * mean.std(ddof=1)
    out = m.take(mask)
    return LidarMap(out.xyz, out.n_raw, out.scan_id, out.point_index, m.raw_points, int((~mask).sum()))
