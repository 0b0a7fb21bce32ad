"""RANSAC on noisy tracks with outlier views: the true inliers are kept, the point is recovered."""

from __future__ import annotations

import pickle

import numpy as np
import pyarrow as pa

from stages.triangulate import TriangulateConfig, triangulate
from tests.worlds.triangulate import K, row_world, tracks_table

NOISE_PX = 1.0
OUTLIER_SHARE = 0.2


def _with_outliers(seed: int = 1, n_apples: int = 40):
    """A noisy world where 20 % of every track's views are displaced by 40-120 px (tracker slips)."""
    w = row_world(n_frames=40, n_apples=n_apples, noise_px=NOISE_PX, seed=seed)
    rng = np.random.default_rng(seed)
    t = w.tracks
    tid, fid = t.column("track_id").to_numpy(), t.column("frame_id").to_numpy()
    uv = np.stack([t.column("u_px").to_numpy(), t.column("v_px").to_numpy()], 1).astype(float)
    bad = np.zeros(len(tid), bool)
    for k in np.unique(tid):
        rows = np.flatnonzero(tid == k)
        bad[rng.choice(rows, int(round(OUTLIER_SHARE * len(rows))), replace=False)] = True
    ang = rng.uniform(0, 2 * np.pi, bad.sum())
    uv[bad] += rng.uniform(40, 120, bad.sum())[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    return w, tracks_table(tid, fid, uv), bad


def test_ransac_keeps_exactly_the_true_inliers():
    w, tracks, bad = _with_outliers()
    out = triangulate(tracks, w.frame_poses, w.camera, config=TriangulateConfig())
    lm, obs = out["landmarks_init"], out["observations_init"]
    assert set(lm.column("status").to_pylist()) == {"accepted"}
    # observations come back sorted by (track, frame), like the input world
    tid, fid = tracks.column("track_id").to_numpy(), tracks.column("frame_id").to_numpy()
    order = np.lexsort((fid, tid))
    assert np.array_equal(obs.column("track_id").to_numpy(), tid[order])
    # clean views are within 1 px noise of a point fitted to them (gate 10 px); slipped views are 40 px off
    assert np.array_equal(obs.column("inlier").to_numpy(), ~bad[order])
    n_true = np.bincount(tid[~bad], minlength=len(w.X))
    assert np.array_equal(lm.column("n_inliers").to_numpy(), n_true[lm.column("track_id").to_numpy()])


def test_ransac_point_error_within_the_noise_bound():
    w, tracks, bad = _with_outliers()
    out = triangulate(tracks, w.frame_poses, w.camera, config=TriangulateConfig())
    lm = out["landmarks_init"]
    ids = lm.column("track_id").to_numpy()
    X = np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    err = np.linalg.norm(X - w.X[ids], axis=1)
    # depth error of a baseline-b triangulation at range z from n views with sigma px noise is about
    # sigma z^2 / (f b) / sqrt(n / 4) (the spread views act like a baseline of about half the track's span)
    tid, fid = tracks.column("track_id").to_numpy(), tracks.column("frame_id").to_numpy()
    bound = []
    for k in ids:
        f = fid[(tid == k) & ~bad]
        span = np.linalg.norm(w.C[f.max()] - w.C[f.min()])
        z = np.linalg.norm(w.X[k] - w.C[f].mean(0))
        bound.append(4 * NOISE_PX * z ** 2 / (K.fx * span / 2) / np.sqrt(len(f) / 4))
    assert (err < np.asarray(bound)).all()


def pickling_map(fn, items):
    """A partition map that ships the task and every partition through pickle, as Dask does."""
    task = pickle.loads(pickle.dumps(fn))
    return [pickle.loads(pickle.dumps(task(pickle.loads(pickle.dumps(i))))) for i in items]


def test_partitioning_does_not_change_the_result():
    w, tracks, _ = _with_outliers(seed=5, n_apples=25)
    a = triangulate(tracks, w.frame_poses, w.camera, config=TriangulateConfig(tracks_per_partition=1000))
    b = triangulate(tracks, w.frame_poses, w.camera, config=TriangulateConfig(tracks_per_partition=4),
                    pmap=pickling_map)
    assert a["landmarks_init"].equals(b["landmarks_init"])
    assert a["observations_init"].equals(b["observations_init"])
    assert b["triangulate_report"]["partitions"] == 7


def test_propagated_invisible_rows_are_not_observations():
    w = row_world(n_frames=30, n_apples=6, noise_px=0.5, seed=2)
    t = w.tracks
    hidden = np.arange(t.num_rows) % 3 == 0
    wild = t.set_column(t.schema.get_field_index("u_px"), "u_px",
                        pa.array(np.where(hidden, 5.0, t.column("u_px").to_numpy()), pa.float32()))
    wild = wild.set_column(wild.schema.get_field_index("visible"), "visible", pa.array(~hidden))
    out = triangulate(wild, w.frame_poses, w.camera, config=TriangulateConfig())
    assert out["triangulate_report"]["observations_dropped"]["not_visible"] == int(hidden.sum())
    assert out["observations_init"].num_rows == int((~hidden).sum())
    assert out["observations_init"].column("inlier").to_numpy().all()
