"""``Poses``: every pose table parsed alike, invalid rows listed, lookups, interpolation and projection."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from schemas.types import matrix_to_quat
from stages.common.poses import Poses
from tests.worlds.projection import EPS, R_NORTH, K, rot_z


def table(frame_id, stamp, R, c, keys=("frame_id", "stamp_ns")) -> pa.Table:
    q = matrix_to_quat(np.asarray(R))
    cols = {"frame_id": pa.array(frame_id, pa.int64()), "stamp_ns": pa.array(stamp, pa.int64())}
    cols = {k: v for k, v in cols.items() if k in keys}
    cols.update({"x_m": c[:, 0], "y_m": c[:, 1], "z_m": c[:, 2],
                 "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
    return pa.table(cols)


def five():
    """Five frames, given out of order: yaw 0.1 rad per frame, 0.5 m east per frame, 0.1 s apart."""
    fid = np.array([3, 0, 4, 1, 2])
    R = np.stack([rot_z(0.1 * f) @ R_NORTH for f in fid])
    c = np.stack([[0.5 * f, 0.0, 1.5] for f in fid])
    return fid, 1_000_000_000 + fid * 100_000_000, R, c


def test_from_table_sorts_by_frame_and_reads_the_pose():
    fid, stamp, R, c = five()
    p = Poses.from_table(table(fid, stamp, R, c))
    assert p.frame_id.tolist() == [0, 1, 2, 3, 4] and len(p) == 5
    order = np.argsort(fid)
    np.testing.assert_array_equal(p.centre, c[order])
    np.testing.assert_array_equal(p.stamp_ns, stamp[order])
    np.testing.assert_array_equal(p.table_row, order)
    # quaternion round trip: a few eps per element
    np.testing.assert_allclose(p.R_wc, R[order], rtol=0, atol=8 * EPS)
    assert len(p.dropped_frame_id) == 0


def test_a_stamp_keyed_table_is_sorted_by_stamp():
    fid, stamp, R, c = five()
    p = Poses.from_table(table(fid, stamp, R, c, keys=("stamp_ns",)))
    assert (np.diff(p.stamp_ns) > 0).all() and (p.frame_id == -1).all()


def test_invalid_rows_are_left_out_and_listed():
    fid, stamp, R, c = five()
    c[0, 0] = np.nan  # frame 3: non-finite position
    t = table(fid, stamp, R, c)
    q = np.stack([t.column(n).to_numpy() for n in ("qx", "qy", "qz", "qw")], 1)
    q[3] = 0.0  # frame 1: zero quaternion
    q[2, 3] = np.inf  # frame 4: non-finite quaternion
    for k, n in enumerate(("qx", "qy", "qz", "qw")):
        t = t.set_column(t.schema.get_field_index(n), n, pa.array(q[:, k]))
    p = Poses.from_table(t)
    assert p.frame_id.tolist() == [0, 2] and p.table_row.tolist() == [1, 4]
    assert p.dropped_frame_id.tolist() == [1, 3, 4]
    assert np.isfinite(p.R_wc).all() and np.isfinite(p.centre).all()


def test_rows_finds_frames_and_flags_the_others():
    fid, stamp, R, c = five()
    p = Poses.from_table(table(fid, stamp, R, c))
    rows, found = p.rows(np.array([4, 7, 0, -1, 2]))
    assert found.tolist() == [True, False, True, False, True]
    assert rows.tolist() == [4, -1, 0, -1, 2]
    sub = p.take(rows[[0, 4]])  # frames 4 and 2
    assert sub.frame_id.tolist() == [4, 2]
    empty = Poses.from_table(table([], [], np.zeros((0, 3, 3)), np.zeros((0, 3))))
    assert len(empty) == 0 and not empty.rows(np.array([0]))[1].any()


def test_interpolation_at_stamps():
    fid, stamp, R, c = five()
    p = Poses.from_table(table(fid, stamp, R, c))
    t0 = 1_000_000_000
    q = np.array([t0 + 150_000_000, t0 + 300_000_000, t0 - 1, t0 + 400_000_001])
    at, ok = p.interpolate(q, max_gap_ns=100_000_000, frame_id=np.array([10, 11, 12, 13]))
    assert ok.tolist() == [True, True, False, False]
    assert at.frame_id.tolist() == [10, 11] and at.stamp_ns.tolist() == q[:2].tolist()
    # halfway between frames 1 and 2: centre 0.75 m east, yaw 0.15 rad (slerp of a yaw is the yaw)
    np.testing.assert_allclose(at.centre, [[0.75, 0.0, 1.5], [1.5, 0.0, 1.5]], rtol=0, atol=8 * EPS)
    np.testing.assert_allclose(at.R_wc, [rot_z(0.15) @ R_NORTH, rot_z(0.3) @ R_NORTH], rtol=0, atol=64 * EPS)
    # a gap wider than allowed gives nothing
    _, ok_tight = p.interpolate(q[:1], max_gap_ns=50_000_000)
    assert not ok_tight.any()


def test_project_and_reprojection_round_trip():
    fid, stamp, R, c = five()
    p = Poses.from_arrays(R, c, frame_id=fid, stamp_ns=stamp)
    X = np.array([[0.2, 3.0, 1.4], [1.0, 2.5, 1.8], [2.1, 4.0, 1.2]])
    rows = np.arange(len(p))
    uv, z = p.project(K, X[:, None, :], rows[None, :])  # every point in every frame
    assert uv.shape == (3, 5, 2) and (z > 0).all()
    assert np.array_equal(p.reprojection_px(K, X[:, None, :], uv, rows[None, :]), np.zeros((3, 5)))
    # back along each pixel at its depth: the point again, to tens of eps of a few metres
    Xc = p.to_camera(X[:, None, :], rows[None, :])
    np.testing.assert_allclose(p.to_world(Xc, rows[None, :]), np.broadcast_to(X[:, None], (3, 5, 3)), rtol=0,
                               atol=64 * EPS * 4.0)
    # one frame for all points (an int row) is the same projection
    uv1, _ = p.project(K, X, 2)
    np.testing.assert_allclose(uv1, uv[:, 2], rtol=0, atol=1e3 * EPS * 1e3)


def test_a_point_behind_a_pose_has_no_pixel_and_infinite_error():
    p = Poses.from_arrays([R_NORTH], [np.zeros(3)])
    X = np.array([[0.0, -2.0, 0.0], [0.0, 2.0, 0.0]])
    uv, z = p.project(K, X, 0)
    assert np.isnan(uv[0]).all() and z[0] == -2.0
    err = p.reprojection_px(K, X, np.array([[K.cx, K.cy], [K.cx, K.cy]]), 0)
    assert np.isinf(err[0]) and err[1] == 0.0


def test_from_arrays_drops_non_finite_rows():
    R = np.stack([R_NORTH, np.full((3, 3), np.nan), R_NORTH])
    c = np.array([[0.0, 0, 0], [1.0, 0, 0], [np.nan, 0, 0]])
    p = Poses.from_arrays(R, c, frame_id=[7, 8, 9])
    assert p.frame_id.tolist() == [7] and p.dropped_frame_id.tolist() == [8, 9]


def test_a_table_without_keys_is_refused():
    with pytest.raises(KeyError):
        Poses.from_table(pa.table({"x_m": [0.0]}))

