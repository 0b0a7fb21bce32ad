"""The refine stage on small worlds: it improves reprojection, poses and landmarks; degenerate inputs end
with a report; the evaluation reads the twin's truth folder."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from schemas import ground_truth as gt
from schemas import landmarks as ls
from schemas.types import matrix_to_quat
from stages.refine import RefineConfig, refine
from stages.triangulate import TriangulateConfig, triangulate
from tests.worlds.refine import perturbed_world
from tests.worlds.triangulate import frame_poses_table
from tests.worlds.yieldmap import georef_report

CFG = RefineConfig()
PIXEL_NOISE_PX = 1.0
"""the pixel noise of the refine_world fixture (perturbed_world's default noise_px)"""


@pytest.fixture(scope="module")
def refined(refine_world):
    w = refine_world
    return refine(w.frame_poses, w.camera, w.landmarks_init, w.observations, None, config=CFG)


def _xyz(t: pa.Table) -> np.ndarray:
    return np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)


def test_outputs_match_their_schemas(refine_world, refined):
    poses = ls.POSES_REFINED.validate(refined["poses_refined"])
    lms = ls.LANDMARKS_REFINED.validate(refined["landmarks_refined"])
    assert poses.num_rows == len(refine_world.C)
    n_acc = refine_world.landmarks_init.column("status").to_pylist().count("accepted")
    assert lms.num_rows == n_acc
    json.dumps(refined["refine_report"])  # JSON-able


def test_refinement_reduces_reprojection_landmark_and_relative_pose_error(refine_world, refined):
    rep = refined["refine_report"]
    assert rep["converged"]
    rp = rep["diagnostics"]["reprojection_px"]
    assert rp["after"]["median"] < rp["before"]["median"] and rp["after"]["p95"] < rp["before"]["p95"]
    # noise-sized: the 2-D norm of isotropic Gaussian pixel noise (sigma per axis) is Rayleigh, median
    # sigma sqrt(2 ln 2) = 1.18 px (1.19 px measured at the truth), 95th percentile sigma sqrt(-2 ln 0.05) =
    # 2.45 px. Fitting the 600 pose and point parameters to the 4764 coordinates would lower the median by
    # sqrt(1 - 600/4764) to 1.10 px, but the graph is not least squares on the pixels alone: at the 10 px
    # reprojection sigma the between factors (measured on the fused motion) and the priors keep it above
    # (1.99 px measured). The bar: the typical refined residual lies within the noise's own 95 % range
    # (before: 33 px).
    assert rp["after"]["median"] < PIXEL_NOISE_PX * np.sqrt(-2 * np.log(0.05))
    lm = refined["landmarks_refined"]
    lmi = refine_world.landmarks_init
    init = lmi.filter(pa.compute.equal(lmi.column("status"), "accepted"))
    tid = lm.column("track_id").to_numpy()
    assert np.array_equal(tid, init.column("track_id").to_numpy())
    e0 = np.linalg.norm(_xyz(init) - refine_world.X[tid], axis=1)
    e1 = np.linalg.norm(_xyz(lm) - refine_world.X[tid], axis=1)
    # the bar is what removing the fused jitter is worth: DLT points through the same fused poses without
    # their jitter (the same drift, seed and pixel noise; 12.7 cm against 23.6 cm with it, 10.7 cm refined)
    drift_only = perturbed_world(jitter_m=0.0, jitter_deg=0.0).landmarks_init
    drift_only = drift_only.filter(pa.compute.equal(drift_only.column("status"), "accepted"))
    assert np.array_equal(drift_only.column("track_id").to_numpy(), tid)
    e_drift = np.linalg.norm(_xyz(drift_only) - refine_world.X[tid], axis=1)
    assert np.median(e1) < np.median(e0) and np.median(e1) < np.median(e_drift)
    assert np.median(lm.column("reproj_after_px").to_numpy()) < np.median(lm.column("reproj_before_px").to_numpy())
    # the fusion jitter is what the paper's graph removes: frame-to-frame motion errors shrink. (The slow
    # drift stays: landmark priors at DLT points triangulated from the fused poses, 5 cm, hold the map
    # to it against 0.5 m ENU priors; see the next test and bench/refine.py --demo.)
    C = _xyz(refined["poses_refined"])
    rpe = lambda P: np.sqrt(np.mean(np.sum((np.diff(P, axis=0) - np.diff(refine_world.C, axis=0)) ** 2, 1)))
    # No closed form for the refined value: the between factors (1 cm) are measured on the fused motion, so
    # they carry the jitter's frame-to-frame error (2 cm smoothed over 4 frames, lag-1 correlation 3/4:
    # 2 cm sqrt(2 (1 - 3/4)) = 1.4 cm per axis, 2.4 cm in 3-D; 2.6 cm measured with the drift), and only the
    # projections know the true motion. A solve that ignored them would keep the fused motion (ratio 1);
    # the bar asks the images to remove a fifth of it (0.68 measured).
    assert rpe(C) < 0.8 * rpe(refine_world.C_fused)


def test_enu_priors_weighted_by_their_noise_remove_the_drift(refine_world):
    # the world's priors are the true centres + 2 cm noise: with that sigma they dominate the fused drift
    cfg = RefineConfig(enu_translation_sigma_m=0.02)
    out = refine(refine_world.frame_poses, refine_world.camera, refine_world.landmarks_init, refine_world.observations,
                 None, config=cfg)
    rms = lambda P: np.sqrt(np.mean(np.sum((P - refine_world.C) ** 2, 1)))
    # weighed by their true noise, the priors are the drift-free information: combined with the rest the
    # poses end no farther from the truth than the priors themselves (2 cm sqrt(3) = 3.5 cm expected, 3.7 cm
    # this seed; 2.1 cm measured refined, 10.7 cm fused)
    assert rms(_xyz(out["poses_refined"])) < rms(frame_poses_prior(refine_world)) < rms(refine_world.C_fused)


def test_pose_corrections_and_between_residuals(refine_world, refined):
    poses = refined["poses_refined"]
    dt = poses.column("dt_m").to_numpy()
    np.testing.assert_allclose(dt, np.linalg.norm(_xyz(poses) - refine_world.C_fused, axis=1), atol=1e-9)
    d = refined["refine_report"]["diagnostics"]
    assert d["pose_correction"]["dt_m"]["max"] == pytest.approx(dt.max())
    assert d["between_residuals"]["before"]["translation_m"]["max"] < 1e-9  # measured on the fused poses
    assert d["between_residuals"]["after"]["translation_normalised"]["mean"] > 0
    worst = d["worst_frames"]
    assert len(worst) == CFG.worst_frames
    assert [w["median_after_px"] for w in worst] == sorted((w["median_after_px"] for w in worst), reverse=True)


def test_marginal_covariances_are_valid(refined):
    cov = np.stack(refined["landmarks_refined"].column("cov_m2").to_numpy(zero_copy_only=False)).reshape(-1, 3, 3)
    np.testing.assert_allclose(cov, np.swapaxes(cov, 1, 2), atol=1e-15)
    ev = np.linalg.eigvalsh(cov)
    assert (ev > 0).all() and (ev.max(1) < CFG.landmark_prior_sigma_m ** 2).all()


def test_nan_poses_are_left_out_and_reported(refine_world):
    C, R = refine_world.C_fused.copy(), refine_world.R_fused.copy()
    C[10:13] = np.nan
    R[40] = np.nan
    prior = refine_world.C.copy()
    prior[50:55] = np.nan  # frames without a GNSS prior keep their pose and between factors
    fp = frame_poses_table(R, C, prior)
    tri = triangulate(refine_world.tracks, fp, refine_world.camera, config=TriangulateConfig())
    out = refine(fp, refine_world.camera, tri["landmarks_init"], tri["observations_init"], None, config=CFG)
    rep = out["refine_report"]
    assert rep["dropped"]["frames_non_finite_pose"] == 4
    assert rep["dropped"]["frames_non_finite_pose_ids"] == [10, 11, 12, 40]
    assert rep["dropped"]["frames_without_prior"] == 5
    ids = out["poses_refined"].column("frame_id").to_numpy()
    assert not np.isin(ids, [10, 11, 12, 40]).any() and len(ids) == len(C) - 4
    assert np.isfinite(_xyz(out["poses_refined"])).all()


def test_every_track_rejected_still_refines_the_poses(refine_world):
    tri = triangulate(refine_world.tracks, refine_world.frame_poses, refine_world.camera,
                      config=TriangulateConfig(min_observations=10_000))
    out = refine(refine_world.frame_poses, refine_world.camera, tri["landmarks_init"], tri["observations_init"], None,
                 config=CFG)
    assert out["landmarks_refined"].num_rows == 0
    assert out["poses_refined"].num_rows == len(refine_world.C)
    rep = out["refine_report"]
    assert rep["status"] == "refined" and rep["problem"]["landmarks"] == 0
    assert rep["diagnostics"]["reprojection_px"]["after"]["count"] == 0


def test_no_finite_pose_ends_with_a_report(refine_world):
    C = np.full_like(refine_world.C_fused, np.nan)
    fp = frame_poses_table(refine_world.R_fused, C)
    out = refine(fp, refine_world.camera, refine_world.landmarks_init, refine_world.observations, None, config=CFG)
    assert out["poses_refined"].num_rows == 0 and out["landmarks_refined"].num_rows == 0
    assert out["refine_report"]["status"].startswith("nothing to refine")
    assert out["refine_report"]["dropped"]["observations_frame_without_pose"] == refine_world.observations.num_rows


def test_frames_without_observations_keep_their_between_factors(refine_world):
    obs = refine_world.observations
    fid = obs.column("frame_id").to_numpy()
    gap = (fid >= 30) & (fid < 45)
    out = refine(refine_world.frame_poses, refine_world.camera, refine_world.landmarks_init, obs.filter(pa.array(~gap)),
                 None, config=CFG)
    poses = out["poses_refined"]
    assert poses.num_rows == len(refine_world.C)
    # the unobserved stretch moves with its neighbours: consecutive corrections differ by at most a few
    # between-factor sigmas
    dxyz = np.diff(_xyz(poses) - refine_world.C_fused, axis=0)
    assert np.linalg.norm(dxyz, axis=1)[29:45].max() < 5 * CFG.between_translation_sigma_m


def _write_truth(folder, world):
    """A minimal truth folder in the twin's layout (schemas.ground_truth)."""
    (folder / "mot" / "gt").mkdir(parents=True)
    n = len(world.X)
    counts = np.bincount(world.tracks.column("track_id").to_numpy(), minlength=n)
    apples = gt.APPLES.table({
        "apple_id": np.arange(n), "row_id": np.full(n, 2, np.int32), "tree_id": np.zeros(n, np.int64),
        "cluster_id": np.arange(n), "x_m": world.X[:, 0], "y_m": world.X[:, 1], "z_m": world.X[:, 2],
        "radius_mm": np.full(n, 40.0), "mass_kg": np.full(n, 0.2), "density_kg_m3": np.full(n, 746.0),
        "depth_in_canopy_m": np.zeros(n), "n_frames_visible": counts.astype(np.int32),
        "n_frames_any_pixel": counts.astype(np.int32), "max_visibility": np.ones(n, np.float32),
        "visible_ever": counts > 0})
    q = matrix_to_quat(world.R)
    f = np.arange(len(world.C))
    poses = gt.CAMERA_POSES.table({"frame_id": f, "stamp_ns": f * 33_333_333, "x_m": world.C[:, 0],
                                   "y_m": world.C[:, 1], "z_m": world.C[:, 2], "qx": q[:, 0], "qy": q[:, 1],
                                   "qz": q[:, 2], "qw": q[:, 3]})
    pq.write_table(apples, gt.truth_path(folder, "apples"))
    pq.write_table(poses, gt.truth_path(folder, "camera_poses"))
    origin = {"latitude_deg": -28.5, "longitude_deg": -50.9, "altitude_m": 960.0}
    gt.truth_path(folder, "scene").write_text(json.dumps({"origin": origin}))
    return origin


def test_evaluation_against_truth(refine_world, tmp_path):
    _write_truth(tmp_path, refine_world)
    # priors weighted by their noise, no robust loss (the paper's graph): poses improve (see above)
    cfg = RefineConfig(enu_translation_sigma_m=0.02, gnss={"loss": "gaussian"})
    out = refine(refine_world.frame_poses, refine_world.camera, refine_world.landmarks_init, refine_world.observations,
                 tmp_path, config=cfg)
    ev = out["refine_report"]["evaluation"]
    assert "skipped" not in ev and ev["frames_compared"] == len(refine_world.C)
    ape = ev["poses"]
    assert ape["refined"]["translation_m"]["rmse"] < ape["fused"]["translation_m"]["rmse"]
    # evo's APE is the plain centre distance and rotation angle here (same frame, no alignment)
    fused = np.linalg.norm(refine_world.C_fused - refine_world.C, axis=1)
    assert ape["fused"]["translation_m"]["rmse"] == pytest.approx(np.sqrt(np.mean(fused ** 2)), rel=1e-9)
    ang = np.degrees(np.arccos(np.clip((np.einsum("nji,nji->n", refine_world.R_fused, refine_world.R) - 1) / 2, -1, 1)))
    assert ape["fused"]["rotation_deg"]["rmse"] == pytest.approx(np.sqrt(np.mean(ang ** 2)), rel=1e-6)
    lm = ev["landmarks"]
    # the DLT points, triangulated through the drifting fused poses, are partly beyond the 25 cm match radius
    assert lm["initial"]["matched"] <= lm["refined"]["matched"] == out["landmarks_refined"].num_rows
    lmr = out["landmarks_refined"]
    e = np.linalg.norm(_xyz(lmr) - refine_world.X[lmr.column("track_id").to_numpy()], axis=1)
    assert lm["refined"]["error_m"]["median"] == pytest.approx(np.median(e))
    n_seen = int((np.bincount(refine_world.tracks.column("track_id").to_numpy()) >= CFG.truth_min_frames).sum())
    assert ev["count"]["true_apples_seen"] == n_seen and ev["count"]["landmarks"] == out["landmarks_refined"].num_rows


def test_evaluation_moves_the_truth_into_the_run_frame(refine_world, tmp_path):
    import pymap3d

    origin = _write_truth(tmp_path, refine_world)
    # a run whose ENU origin lies 30 m east and 12 m north of the scene origin: its coordinates are shifted
    lat, lon, h = pymap3d.enu2geodetic(30.0, 12.0, 0.0, origin["latitude_deg"], origin["longitude_deg"],
                                       origin["altitude_m"])
    run_origin = {"latitude_deg": float(lat), "longitude_deg": float(lon), "altitude_m": float(h)}
    shift = np.array([30.0, 12.0, 0.0])
    fp = frame_poses_table(refine_world.R_fused, refine_world.C_fused - shift, frame_poses_prior(refine_world) - shift)
    lmi = refine_world.landmarks_init
    for c, k in (("x_m", 0), ("y_m", 1), ("z_m", 2)):
        lmi = lmi.set_column(lmi.schema.get_field_index(c), lmi.schema.field(c),
                             pa.array(lmi.column(c).to_numpy() - shift[k]))
    out = refine(fp, refine_world.camera, lmi, refine_world.observations, tmp_path, config=CFG,
                 georef=georef_report((run_origin["latitude_deg"], run_origin["longitude_deg"], run_origin["altitude_m"]),
                                      32722))
    ev = out["refine_report"]["evaluation"]
    assert "skipped" not in ev
    # over 30 m the ENU frames differ by the earth's curvature only: sub-millimetre
    assert ev["poses"]["fused"]["translation_m"]["rmse"] == pytest.approx(
        np.sqrt(np.mean(np.sum((refine_world.C_fused - refine_world.C) ** 2, 1))), abs=1e-3)
    # without the georef origin the 32 m offset is detected and the evaluation skipped, not garbage
    out2 = refine(fp, refine_world.camera, lmi, refine_world.observations, tmp_path, config=CFG)
    assert "skipped" in out2["refine_report"]["evaluation"]


def frame_poses_prior(world) -> np.ndarray:
    fp = world.frame_poses
    return np.stack([fp.column(c).to_numpy(zero_copy_only=False) for c in ("prior_x_m", "prior_y_m", "prior_z_m")], 1)
