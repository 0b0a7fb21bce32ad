"""The LiDAR map: every scan moved into ENU by its pose at the scan stamp, voxel-downsampled, outliers removed.

Frames: scan points are in the LiDAR frame; ``T_camera_lidar (4, 4)`` maps them into the camera's optical
frame (x right, y down, z forward), and the camera-to-ENU pose interpolated at the scan stamp
(:meth:`stages.common.poses.Poses.interpolate`) maps them into ENU: ``X = R_wc (R_cl p + t_cl) + centre``.

The voxel grid is computed here with NumPy rather than Open3D's ``voxel_down_sample`` so that every map
point keeps the raw points it stands for (their count, and one representative ``scan_id``/``point_index``
through which evaluation code reads the twin's per-point labels); the statistical outlier removal is
Open3D's. A scan whose stamp has no pose within ``max_gap_ns`` is left out and counted.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from schemas.types import quat_to_matrix
from stages.common.poses import Poses

log = logging.getLogger(__name__)


def extrinsic_matrix(translation_m, rotation_quat_xyzw) -> np.ndarray:
    """``T (4, 4)`` from a translation [m] and a unit quaternion ``(x, y, z, w)``."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(np.asarray(rotation_quat_xyzw, float).reshape(1, 4))[0]
    T[:3, 3] = np.asarray(translation_m, float).reshape(3)
    return T


@dataclass(frozen=True)
class ScanCloud:
    """Raw scan points in ENU: ``xyz (N, 3)`` [m, ENU], ``scan_id (N,)``, ``point_index (N,)`` (index within
    its scan message), ``lidar_centre (S, 3)`` [m, ENU] of each kept scan, ``scans_kept``/``scans_dropped``."""

    xyz: np.ndarray
    scan_id: np.ndarray
    point_index: np.ndarray
    scans_kept: int
    scans_dropped: int


def scans_to_enu(scan_id: np.ndarray, stamp_ns: np.ndarray, xyz_lidar: np.ndarray, poses: Poses,
                 T_camera_lidar: np.ndarray, max_gap_ns: int, max_range_m: float = np.inf) -> ScanCloud:
    """Raw scan points ``xyz_lidar (N, 3)`` [m, LiDAR frame] of scans ``scan_id (N,)`` stamped ``stamp_ns (N,)``
    (scans contiguous, as the LIDAR table stores them) moved into ENU by the camera pose interpolated at each
    scan's stamp and the extrinsic ``T_camera_lidar``; returns farther than ``max_range_m`` [m] from the
    sensor are left out (``point_index`` still counts them)."""
    scan_id = np.asarray(scan_id, np.int64)
    starts = np.flatnonzero(np.r_[True, scan_id[1:] != scan_id[:-1]]) if len(scan_id) else np.zeros(0, np.int64)
    point_index = np.arange(len(scan_id), dtype=np.int64) - np.repeat(starts, np.diff(np.r_[starts, len(scan_id)]))
    scan_stamps = np.asarray(stamp_ns, np.int64)[starts]
    at, ok = poses.interpolate(scan_stamps, max_gap_ns)
    # per scan: LiDAR -> ENU as one rotation and translation, applied to that scan's points
    R = at.R_wc @ T_camera_lidar[:3, :3]
    t = at.R_wc @ T_camera_lidar[:3, 3] + at.centre
    scan_of_point = np.repeat(np.cumsum(ok) - 1, np.diff(np.r_[starts, len(scan_id)]))
    keep = np.repeat(ok, np.diff(np.r_[starts, len(scan_id)]))
    xyz_lidar = np.asarray(xyz_lidar)
    if np.isfinite(max_range_m):
        keep &= np.einsum("ij,ij->i", xyz_lidar, xyz_lidar) <= max_range_m ** 2
    p = xyz_lidar[keep].astype(np.float64)
    k = scan_of_point[keep]
    out = np.einsum("nij,nj->ni", R[k], p) + t[k]
    if (~ok).any():
        log.warning("lidar map: %d of %d scans have no pose within %.0f ms of their stamp; left out",
                    int((~ok).sum()), len(ok), max_gap_ns / 1e6)
    return ScanCloud(out, scan_id[keep], point_index[keep], int(ok.sum()), int((~ok).sum()))


@dataclass(frozen=True)
class LidarMap:
    """The downsampled map: ``xyz (M, 3)`` [m, ENU] voxel means, ``n_raw (M,)`` raw points per map point,
    ``scan_id``/``point_index (M,)`` of one raw point of each (its representative), ``raw_points`` before the
    grid, ``outliers`` removed by the statistical filter."""

    xyz: np.ndarray
    n_raw: np.ndarray
    scan_id: np.ndarray
    point_index: np.ndarray
    raw_points: int
    outliers: int

    def take(self, mask: np.ndarray) -> LidarMap:
        """The map points where ``mask``; counts of raw points and outliers kept."""
        return LidarMap(self.xyz[mask], self.n_raw[mask], self.scan_id[mask], self.point_index[mask],
                        self.raw_points, self.outliers)


def voxel_grid(cloud: ScanCloud, voxel_m: float) -> LidarMap:
    """One point per occupied cube of side ``voxel_m`` [m]: the mean of its raw points. The keys are built and
    the cloud summed one axis at a time, so no ``(N, 3)`` temporary of the cloud is held."""
    if not len(cloud.xyz):
        z = np.zeros(0, np.int64)
        return LidarMap(np.zeros((0, 3)), z, z, z, 0, 0)
    lo = cloud.xyz.min(0)
    # one int64 key per cell: 21 bits per axis covers 2^21 voxels (42 km at 2 cm) along each axis
    key = np.zeros(len(cloud.xyz), np.int64)
    for axis, shift in ((0, 42), (1, 21), (2, 0)):
        key |= np.floor((cloud.xyz[:, axis] - lo[axis]) / voxel_m).astype(np.int64) << shift
    order = np.argsort(key, kind="stable")
    ks = key[order]
    del key
    first = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    del ks
    n = np.diff(np.r_[first, len(order)])
    mean = np.empty((len(first), 3), np.float64)
    for axis in range(3):
        mean[:, axis] = np.add.reduceat(cloud.xyz[order, axis], first) / n
    rep = order[first]
    return LidarMap(mean, n.astype(np.int64), cloud.scan_id[rep], cloud.point_index[rep], len(cloud.xyz), 0)


QUERY_BLOCK = 262_144
"""map points per block of the outlier filter's neighbour search (bounds its ``(block, k)`` arrays) [-]"""


SOR_LEAF_SIZE = 32
"""points per leaf of the outlier filter's KD-tree: with SciPy's cKDTree, 20-neighbour queries on 2 M map points of
the quarter paper-lite block took 5.4 / 4.9 / 5.0 s at leaves of 16 (its default) / 32 / 64; pykdtree at 16 / 32,
1 M of its 7.5 M points: 1.70 / 1.56 s (the same distances) [-]"""


def remove_outliers(m: LidarMap, neighbours: int, std_ratio: float) -> LidarMap:
    """Statistical outlier removal (Rusu et al. 2008, as Open3D's ``remove_statistical_outlier``): a point
    whose mean distance to its ``neighbours`` nearest points (itself included) exceeds the map's mean by
    ``std_ratio`` sample standard deviations is dropped. An exact KD-tree search keeps it the same on every
    run, whatever the thread count (Open3D's search depends on its OpenMP threads, isl-org/Open3D#2344):
    pykdtree's (OpenMP threads over the query points), whose distances are SciPy's cKDTree's bit for bit
    (``tests/test_semantic_mapbuild.py``) in 0.69 of its time on one thread (the quarter paper-lite block's
    map, AMD EPYC). The tree has leaves of ``SOR_LEAF_SIZE`` points, and the search runs in blocks of
    ``QUERY_BLOCK`` points that keep only their mean distances."""
    from pykdtree.kdtree import KDTree

    k = int(neighbours)
    if len(m.xyz) <= k:
        return m
    xyz = np.ascontiguousarray(m.xyz, np.float64)
    tree = KDTree(xyz, leafsize=SOR_LEAF_SIZE)
    mean = np.empty(len(xyz), np.float64)
    for a in range(0, len(xyz), QUERY_BLOCK):
        dist, _ = tree.query(xyz[a:a + QUERY_BLOCK], k=k)
        mean[a:a + len(dist)] = dist.reshape(len(dist), -1).mean(1)
    del tree
    mask = mean < mean.mean() + float(std_ratio) * mean.std(ddof=1)
    out = m.take(mask)
    return LidarMap(out.xyz, out.n_raw, out.scan_id, out.point_index, m.raw_points, int((~mask).sum()))


def build_map(cloud: ScanCloud, voxel_m: float, sor_neighbours: int, sor_std_ratio: float) -> LidarMap:
    """The map of a cloud in ENU: :func:`voxel_grid`, then :func:`remove_outliers`."""
    m = remove_outliers(voxel_grid(cloud, voxel_m), sor_neighbours, sor_std_ratio)
    log.info("lidar map: %d raw points -> %d voxels of %.3f m, %d outliers removed", m.raw_points, len(m.xyz),
             voxel_m, m.outliers)
    return m


def thin(m: LidarMap, voxel_m: float) -> LidarMap:
    """One point per cube of side ``voxel_m`` [m] of map ``m`` (the first point of each, its representative
    kept; ``n_raw`` summed): coarser ground, whose detail nothing downstream needs."""
    if not len(m.xyz):
        return m
    cell = np.floor((m.xyz - m.xyz.min(0)) / voxel_m).astype(np.int64)
    key = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    n = np.bincount(inv, weights=m.n_raw, minlength=len(first)).astype(np.int64)
    return LidarMap(m.xyz[first], n, m.scan_id[first], m.point_index[first], m.raw_points, m.outliers)


def concat(a: LidarMap, b: LidarMap) -> LidarMap:
    """Two parts of one map as one (raw counts of ``a``; outliers of both)."""
    return LidarMap(np.vstack([a.xyz, b.xyz]), np.r_[a.n_raw, b.n_raw], np.r_[a.scan_id, b.scan_id],
                    np.r_[a.point_index, b.point_index], a.raw_points, a.outliers + b.outliers)


def load_pcd(path) -> np.ndarray:
    """Points ``(N, 3)`` [m, sensor frame] of a PCD file (ASCII or binary, as Open3D reads it)."""
    from pathlib import Path

    import open3d as o3d

    from schemas.errors import InputDataError, InputNotFoundError

    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"point cloud file {path} not found")
    xyz = np.asarray(o3d.io.read_point_cloud(str(path)).points, np.float64)
    if not len(xyz):
        raise InputDataError(f"{path}: no points could be read (not a PCD/PLY point cloud, or empty)")
    return xyz[np.isfinite(xyz).all(1)]


def single_scan(xyz: np.ndarray) -> ScanCloud:
    """One scan already in its map frame (no poses): every point its own ``point_index``."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    return ScanCloud(xyz, np.zeros(len(xyz), np.int64), np.arange(len(xyz), dtype=np.int64), 1, 0)
