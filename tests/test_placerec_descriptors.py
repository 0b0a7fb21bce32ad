"""Scan Context on the real Ouster orchard scan (shared data): shape, determinism, invariance to a yaw rotation;
the FFT column-shift distance against its definition; the FAISS index round trip."""

from __future__ import annotations

import numpy as np
import pytest

from stages.placerec.config import IndexConfig, ScanContextConfig
from stages.placerec.index import build_index, kind_of, load_index, save_index, search
from stages.placerec.scancontext import ring_key, scan_context, shift_distance
from tests.conftest import SHARED_DATA, shared_file

CFG = ScanContextConfig()
SECTOR_DEG = 360.0 / CFG.sectors


@pytest.fixture(scope="module")
def ouster() -> np.ndarray:
    import open3d as o3d

    f = shared_file(SHARED_DATA / "orchard_lidar_ouster" / "orchard_colored.pcd")  # a full 360 deg scan
    return np.asarray(o3d.io.read_point_cloud(str(f)).points, np.float32)


def _yaw(p: np.ndarray, deg: float) -> np.ndarray:
    a = np.radians(deg)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]], np.float32)
    return p @ R.T


def test_real_scan_shape_and_determinism(ouster):
    sc = scan_context(ouster, CFG)
    assert sc.shape == (CFG.rings, CFG.sectors) and sc.dtype == np.float32
    # a tree row within 20 m: a good share of the bins hold returns, every height is >= 0 (offset, clipped)
    assert (sc > 0).mean() > 0.3 and sc.min() >= 0
    assert np.array_equal(sc, scan_context(ouster.copy(), CFG))
    assert ring_key(sc).shape == (CFG.rings,)


@pytest.mark.parametrize("sectors", [7, 15, 22])
def test_yaw_by_whole_sectors_is_a_column_roll(ouster, sectors):
    sc = scan_context(ouster, CFG)
    rot = scan_context(_yaw(ouster, sectors * SECTOR_DEG), CFG)
    d, shift = shift_distance(rot, sc[None])
    # the same bins, except points within float32 rounding of a sector border (a handful of 60k)
    assert shift[0] == sectors and d[0] < 1e-3
    # a border point can move one bin's maximum to its neighbour: a ring mean changes by at most one bin / sectors
    assert np.abs(ring_key(rot) - ring_key(sc)).max() <= sc.max() / CFG.sectors


def test_yaw_between_sectors_stays_closer_than_another_place(ouster):
    sc = scan_context(ouster, CFG)
    d_rot, shift = shift_distance(scan_context(_yaw(ouster, 45.0), CFG), sc[None])
    # the same scan one corridor (3.5 m) across is another place; a half-sector rotation moves each point by at
    # most half a bin, so it stays nearer than that
    d_other, _ = shift_distance(scan_context(ouster + np.float32([0, 3.5, 0]), CFG), sc[None])
    assert d_rot[0] < d_other[0] / 2 and shift[0] in (7, 8)


def test_shift_distance_matches_its_definition():
    rng = np.random.default_rng(0)
    q = rng.random((CFG.rings, 12)) * (rng.random((CFG.rings, 12)) > 0.3)
    q[:, 3] = 0  # an empty column
    cands = rng.random((4, CFG.rings, 12)) * (rng.random((4, CFG.rings, 12)) > 0.3)
    d, s = shift_distance(q, cands)
    for k, c in enumerate(cands):
        per_shift = []
        for sh in range(12):
            r = np.roll(c, sh, axis=1)
            nq, nr = np.linalg.norm(q, axis=0), np.linalg.norm(r, axis=0)
            v = (nq > 0) & (nr > 0)
            per_shift.append(1 - np.mean((q[:, v] * r[:, v]).sum(0) / nq[v] / nr[v]))
        assert d[k] == pytest.approx(min(per_shift), abs=1e-9) and s[k] == int(np.argmin(per_shift))


@pytest.mark.parametrize("kind", ["flat", "ivfpq"])
def test_index_round_trip_same_neighbours(tmp_path, kind):
    rng = np.random.default_rng(1)
    keys = rng.normal(size=(4000, 20)).astype(np.float32)
    queries = keys[:50] + rng.normal(0, 0.01, (50, 20)).astype(np.float32)
    cfg = IndexConfig(kind=kind, nlist=16, nprobe=4, pq_m=10)
    index = build_index(keys, cfg)
    d0, i0 = search(index, queries, 5)
    back = load_index(save_index(index, tmp_path / "index.faiss"))
    d1, i1 = search(back, queries, 5)
    assert kind_of(back) == kind and back.ntotal == len(keys)
    assert np.array_equal(i0, i1) and np.array_equal(d0, d1)
    if kind == "flat":  # exact: the brute-force numpy answer
        brute = np.argsort(((queries[:, None] - keys[None]) ** 2).sum(-1), axis=1, kind="stable")[:, :5]
        assert np.array_equal(i0, brute)
    # each query is a slightly moved key: its own entry comes first (PQ codes 20 floats in 10 bytes, still
    # far finer than the spacing of 4000 random keys)
    assert np.mean(i0[:, 0] == np.arange(50)) > 0.9
