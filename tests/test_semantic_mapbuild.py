"""The bounded-memory map build (the semantic stage's streamed read, the common voxel grid and outlier filter)
gives the one-shot steps' map bit for bit.

A small synthetic recording: scans of a ground plane, two tree blobs, returns beyond the range limit and a
few stray points, taken from a sensor moving along x; one scan's stamp lies past the poses (it is dropped).
The LiDAR table is written with one row group per scan and read a few rows at a time, so the streamed read
crosses many batches. The one-shot voxel grid and outlier filter are written out here as the oracles: the whole
cloud at once, in the same arithmetic order (a per-voxel sum of each axis, the k distances' mean).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from schemas import sensors
from schemas.table import TableRef
from stages.common import lidarmap as lm
from stages.common.poses import Poses
from stages.semantic import mapbuild as mb
from stages.semantic.reflectance import representative_intensity

MAX_GAP_NS = 200_000_000
MAX_RANGE_M = 6.0


def _scan(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points in the sensor frame: ground 1.5 m below, two blobs, far returns, strays."""
    ground = np.c_[rng.uniform(-4, 4, (n, 2)), np.full(n, -1.5) + rng.normal(0, 0.01, n)]
    blobs = np.vstack([rng.normal(c, 0.2, (n // 2, 3)) for c in ([2.0, 1.0, 0.0], [-1.0, 2.5, 0.3])])
    far = np.c_[rng.uniform(7, 9, (n // 10, 1)), rng.uniform(-1, 1, (n // 10, 2))]
    stray = rng.uniform(-5, 5, (n // 50, 3))
    return np.vstack([ground, blobs, far, stray]).astype(np.float32)


def one_shot_voxel_grid(cloud: lm.ScanCloud, voxel_m: float) -> lm.LidarMap:
    """Every voxel's mean at once, from an ``(N, 3)`` cell index and the sorted cloud."""
    cell = np.floor((cloud.xyz - cloud.xyz.min(0)) / voxel_m).astype(np.int64)
    key = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]
    order = np.argsort(key, kind="stable")
    first = np.flatnonzero(np.r_[True, key[order][1:] != key[order][:-1]])
    n = np.diff(np.r_[first, len(order)])
    rep = order[first]
    return lm.LidarMap(np.add.reduceat(cloud.xyz[order], first, axis=0) / n[:, None], n, cloud.scan_id[rep],
                       cloud.point_index[rep], len(cloud.xyz), 0)


def one_shot_outliers(m: lm.LidarMap, k: int, std_ratio: float) -> lm.LidarMap:
    """Statistical outlier removal from every point's k distances at once (a balanced tree)."""
    from scipy.spatial import cKDTree

    mean = cKDTree(m.xyz).query(m.xyz, k=k)[0].mean(1)
    mask = mean < mean.mean() + std_ratio * mean.std(ddof=1)
    out = m.take(mask)
    return lm.LidarMap(out.xyz, out.n_raw, out.scan_id, out.point_index, m.raw_points, int((~mask).sum()))


@pytest.fixture()
def recording(tmp_path):
    rng = np.random.default_rng(7)
    stamps = np.arange(12, dtype=np.int64) * 100_000_000
    poses = pa.table({"frame_id": np.arange(12, dtype=np.int64), "stamp_ns": stamps,
                      "x_m": np.linspace(0, 1.1, 12), "y_m": np.zeros(12), "z_m": np.full(12, 1.5),
                      "qx": np.zeros(12), "qy": np.zeros(12), "qz": np.zeros(12), "qw": np.ones(12)})
    path = tmp_path / "lidar.parquet"
    writer = None
    for s, stamp in enumerate(np.r_[stamps[:-1] + 40_000_000, stamps[-1] + 10 * MAX_GAP_NS]):
        xyz = _scan(rng, 400)
        t = sensors.LIDAR.table({"scan_id": np.full(len(xyz), s, np.int32), "stamp_ns": np.full(len(xyz), stamp),
                                 "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2],
                                 "intensity": rng.uniform(0, 255, len(xyz)).astype(np.float32)})
        writer = writer or pq.ParquetWriter(path, t.schema)
        writer.write_table(t)
    writer.close()
    return TableRef(str(path), sensors.LIDAR), Poses.from_table(poses)


def test_the_streamed_map_is_the_one_shot_map_bit_for_bit(recording, monkeypatch):
    lidar, poses = recording
    T = np.eye(4)
    monkeypatch.setattr(mb, "ROWS_PER_READ", 1000)  # 2-3 scans a read
    monkeypatch.setattr(lm, "QUERY_BLOCK", 257)  # many blocks of the neighbour search, the last one short
    t = lidar.read()
    raw = np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    sid, inten = t.column("scan_id").to_numpy(), t.column("intensity").to_numpy()
    want = lm.scans_to_enu(sid, t.column("stamp_ns").to_numpy(), raw, poses, T, MAX_GAP_NS, MAX_RANGE_M)
    got, returns = mb.enu_cloud(lidar, poses, T, MAX_GAP_NS, MAX_RANGE_M)
    # the last scan has no pose within the gap, and returns past the range are left out
    assert (got.scans_kept, got.scans_dropped) == (want.scans_kept, want.scans_dropped) == (11, 1)
    assert len(got.xyz) < len(raw)
    assert np.array_equal(got.xyz, want.xyz) and np.array_equal(got.scan_id, want.scan_id)
    assert np.array_equal(got.point_index, want.point_index)

    grid_want, grid_got = one_shot_voxel_grid(want, 0.05), lm.voxel_grid(got, 0.05)
    assert grid_got.raw_points == grid_want.raw_points and len(grid_got.xyz) < len(got.xyz)
    for field in ("xyz", "n_raw", "scan_id", "point_index"):
        assert np.array_equal(getattr(grid_got, field), getattr(grid_want, field)), field
    assert np.array_equal(returns.at(grid_got.scan_id, grid_got.point_index),
                          representative_intensity(sid, inten, grid_want.scan_id, grid_want.point_index))

    sor_want, sor_got = one_shot_outliers(grid_want, 20, 2.0), lm.remove_outliers(grid_got, 20, 2.0)
    assert sor_got.outliers == sor_want.outliers > 0  # the strays are found
    assert np.array_equal(sor_got.xyz, sor_want.xyz) and np.array_equal(sor_got.scan_id, sor_want.scan_id)
