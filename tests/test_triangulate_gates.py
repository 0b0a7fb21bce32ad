"""Every gate rejects the track it should, with its reason; degenerate runs end with a report."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from schemas import landmarks as ls
from stages.triangulate import TriangulateConfig, triangulate
from stages.triangulate.gates import Reject
from tests.worlds.triangulate import (K, R_NORTH, camera_table, frame_poses_table, project, row_world,
                                    straight_poses, tracks_table)

CFG = TriangulateConfig()


def _track(R, C, X, frames, track_id, noise_px=0.0, seed=0):
    uv, z = project(R[frames], C[frames], X[None])
    uv = uv[:, 0] + np.random.default_rng(seed).normal(0, noise_px, (len(frames), 2)) if noise_px else uv[:, 0]
    return tracks_table(np.full(len(frames), track_id), np.asarray(frames), uv, z[:, 0])


def _run(tracks, R, C, config=CFG):
    out = triangulate(tracks, frame_poses_table(R, C), camera_table(), config=config)
    lm = ls.LANDMARKS_INIT.validate(out["landmarks_init"])
    return dict(zip(lm.column("track_id").to_pylist(), lm.column("reject_reason").to_pylist())), out


def _concat(*tables):
    return pa.concat_tables(tables)


def test_each_gate_rejects_its_track_and_records_the_reason():
    R, C = straight_poses(60, 0.05)  # 2.95 m of straight track, 5 cm per frame
    ok = np.array([1.5, 2.0, 1.6])
    behind = np.array([1.5, -2.0, 1.6])  # south of a camera looking north
    # parallax of a baseline b at range d is about b / d: 2 cm at 3 m is 0.38 deg < 1.2 deg
    tiny = np.array([0.025, 3.0, 1.5])
    far = np.array([1.5, 8.0, 1.5])  # 8 m > 5 m, with a 2.95 m baseline (20 deg of parallax)
    tracks = _concat(
        _track(R, C, ok, range(0, 60), 0),
        _track(R, C, ok, range(10, 14), 1),  # 4 observations < 5
        _track(R, C, behind, range(0, 60, 2), 2),
        _track(R, C, far, range(0, 60), 4),
    )
    # the tiny-parallax track: frames 60-65, 4 mm apart (2 cm in all), appended to the poses
    R2, C2 = straight_poses(6, 0.004)
    Rall, Call = np.concatenate([R, R2]), np.concatenate([C, C2])
    tracks = _concat(tracks, _track(Rall, Call, tiny, range(60, 66), 3))
    reasons, out = _run(tracks, Rall, Call)
    assert reasons == {0: None, 1: Reject.TOO_FEW_OBSERVATIONS.label, 2: Reject.BEHIND_CAMERA.label,
                       3: Reject.PARALLAX.label, 4: Reject.TOO_FAR.label}
    lm = out["landmarks_init"]
    par = dict(zip(lm.column("track_id").to_pylist(), lm.column("max_parallax_deg").to_pylist()))
    b = np.linalg.norm(Call[65] - Call[60])
    assert par[3] == pytest.approx(np.degrees(b / np.linalg.norm(tiny - Call[62:64].mean(0))), rel=0.05)
    rng = dict(zip(lm.column("track_id").to_pylist(), lm.column("range_m").to_pylist()))
    assert rng[4] > CFG.max_range_m
    # only the accepted landmark's observations are written
    assert set(out["observations_init"].column("track_id").to_pylist()) == {0}
    rep = out["triangulate_report"]
    assert rep["accepted"] == 1
    assert {k: v for k, v in rep["rejected"].items() if v} == {"too_few_observations": 1, "behind_camera": 1,
                                                              "parallax": 1, "too_far": 1}


def test_a_track_seen_from_one_place_is_rejected_not_crashed():
    # a parked camera: 8 frames with the same pose; with and without pixel noise
    R = np.repeat(R_NORTH[None], 8, 0)
    C = np.repeat([[0.0, 0.0, 1.5]], 8, 0)
    X = np.array([0.3, 2.0, 1.4])
    tracks = _concat(_track(R, C, X, range(8), 0), _track(R, C, X, range(8), 1, noise_px=2.0))
    reasons, out = _run(tracks, R, C)
    assert reasons == {0: Reject.SINGLE_VIEWPOINT.label, 1: Reject.SINGLE_VIEWPOINT.label}
    assert out["triangulate_report"]["all_rejected"]
    assert out["observations_init"].num_rows == 0


def test_parallel_rays_are_degenerate():
    # the same pixel in every frame while the camera translates: rays meet only at infinity
    R, C = straight_poses(10, 0.1)
    uv = np.tile([[700.0, 300.0]], (10, 1))
    reasons, _ = _run(tracks_table(np.zeros(10, int), np.arange(10), uv), R, C)
    assert reasons == {0: Reject.DEGENERATE.label}


def test_inconsistent_views_have_too_few_inliers():
    R, C = straight_poses(10, 0.1)
    uv = np.random.default_rng(4).uniform([0, 0], [K.width, K.height], (10, 2))
    reasons, _ = _run(tracks_table(np.zeros(10, int), np.arange(10), uv), R, C)
    assert reasons == {0: Reject.TOO_FEW_INLIERS.label}


def test_median_reprojection_gate():
    # 30 px noise inside a widened 100 px inlier gate: every view an inlier, median error above 20 px
    R, C = straight_poses(40, 0.05)
    X = np.array([1.0, 2.0, 1.5])
    tracks = _concat(_track(R, C, X, range(40), 0, noise_px=30.0, seed=1),
                     _track(R, C, X, range(40), 1, noise_px=1.0, seed=2))
    reasons, _ = _run(tracks, R, C, TriangulateConfig(inlier_gate_px=100.0))
    assert reasons == {0: Reject.REPROJECTION.label, 1: None}


def test_every_track_rejected_gives_empty_observations_and_a_report():
    w = row_world(n_frames=40, n_apples=10)
    short = w.tracks.filter(pa.compute.less(w.tracks.column("frame_id"), 4))  # 4 frames < 5
    out = triangulate(short, w.frame_poses, w.camera, config=CFG)
    lm = ls.LANDMARKS_INIT.validate(out["landmarks_init"])
    assert lm.num_rows == len(np.unique(short.column("track_id").to_numpy()))
    assert set(lm.column("reject_reason").to_pylist()) == {"too_few_observations"}
    assert ls.OBSERVATIONS.validate(out["observations_init"]).num_rows == 0
    assert out["triangulate_report"]["all_rejected"] and out["triangulate_report"]["accepted"] == 0


def test_no_tracks_at_all():
    w = row_world(n_frames=10, n_apples=3)
    out = triangulate(w.tracks.slice(0, 0), w.frame_poses, w.camera, config=CFG)
    assert out["landmarks_init"].num_rows == 0 and out["observations_init"].num_rows == 0
    assert out["triangulate_report"]["tracks"] == 0


def test_nan_poses_drop_their_observations_and_are_counted():
    w = row_world(n_frames=40, n_apples=12)
    C = w.C.copy()
    R = w.R.copy()
    C[5:9] = np.nan  # four frames with a NaN position, two with a NaN rotation
    R[20:22] = np.nan
    out = triangulate(w.tracks, frame_poses_table(R, C), w.camera, config=CFG)
    fid = w.tracks.column("frame_id").to_numpy()
    bad = ((fid >= 5) & (fid < 9)) | ((fid >= 20) & (fid < 22))
    assert out["triangulate_report"]["observations_dropped"]["non_finite_pose"] == int(bad.sum())
    assert not np.isin(out["observations_init"].column("frame_id").to_numpy(), np.r_[5:9, 20:22]).any()
    lm = out["landmarks_init"]
    X = np.stack([lm.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    assert np.linalg.norm(X - w.X[lm.column("track_id").to_numpy()], axis=1).max() < 1e-3


def test_frames_without_pose_are_counted():
    w = row_world(n_frames=30, n_apples=5)
    fp = w.frame_poses.filter(pa.compute.greater_equal(w.frame_poses.column("frame_id"), 3))
    out = triangulate(w.tracks, fp, w.camera, config=CFG)
    fid = w.tracks.column("frame_id").to_numpy()
    assert out["triangulate_report"]["observations_dropped"]["no_pose"] == int((fid < 3).sum())
