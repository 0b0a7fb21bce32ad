"""Refine solvers at paper scale against pycolmap's bundle adjustment (Ceres) on the same problem.

Builds an orchard traversal with the paper's geometry (section 4.1: 11,307 poses, ~9,700 landmarks,
~410,000 projection factors): a side-looking camera (1920x1200, f = 1100 px) driving 8 passes along
palmette walls 3.5 m apart with headland U-turns, apples on the walls, 2 px pixel noise, fused poses with
smooth residual error (tens of cm, ~1-2 deg) and GNSS position priors. Tracks go through the triangulate
stage (DLT/RANSAC/gates) like a real run, then:

* the *reduced* problem -- projection factors (sigma 1 px, no robust loss) and pose position priors only,
  on frames with at least 3 observations -- is solved by the batch GTSAM solvers of the refine stage and by
  pycolmap's pose-prior bundle adjuster (Ceres, direct sparse Schur solver forced through
  ``max_num_images_direct_sparse_cpu_solver``, ``function_tolerance`` 1e-5, 2 threads; ``ceres-defaults``
  leaves pycolmap's solver choice, ``ceres-wide-trust`` also starts LM from a 1e16 trust region). All
  final states are scored by one numpy implementation of the same cost. isam2-incremental cannot run
  per frame on it (a new frame's pose sees only landmarks not yet triangulated) and is skipped there.
* with ``--variants``, LM with the other orderings and linear solvers on the reduced problem.
* with ``--paper-graph``, the full paper graph (Huber projection, between, ENU prior, gauge and
  landmark priors) is also solved by each GTSAM solver (the per-frame ones, isam2-incremental and
  isam2-fixed-lag, only there), with its final cost against LM's, and the landmark marginals are timed; with
  ``--imu`` also that graph with the refine stage's IMU factors (a gyro factor per frame interval, an
  attitude factor per frame, the widened gauge), from noise-free samples of the true rotations; with
  ``--closures SHARE`` also that graph with the stage's cross-side loop closures (its alignment round: a
  first LM solve, the landmark marginals, one closure per apple seen from both corridors, the solve
  again), on a world where SHARE more apples per face apple hang in the wall's centre plane.
* with ``--demo DIR``, instead, the twin's run in DIR goes through ingest, georef, the truth tracks
  (truth/mot/gt/gt.txt), triangulate and refine, and the before/after evaluation is printed.

Every solver runs in a fresh process (peak RSS is that process's); wall and CPU time cover the solve only
(graph construction is reported apart). The machine may be shared: rerun for stable numbers.

    python bench/refine.py [--scale 1.0] [--solvers lm isam2-batch isam2-incremental isam2-fixed-lag ceres ...]
                           [--variants] [--paper-graph [--imu] [--closures 0.1]] [--dir /tmp/orchard-bench-refine]
    python bench/refine.py --demo /tmp/sim-demo [--georef '{"align": "none"}'] [--refine '{...}']
        (after `orchard sim demo --out /tmp/sim-demo`)
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

FX, CX, CY, W, H = 1100.0, 960.0, 600.0, 1920, 1200
PIXEL_SIGMA = 2.0
PRIOR_SIGMA = 0.05
REDUCED_PRIOR_SIGMA = 0.5


def _smooth(rng, s: np.ndarray, amp: float, wavelengths=(15.0, 40.0, 110.0)) -> np.ndarray:
    """A smooth random signal along arc length ``s`` [m] with RMS about ``amp``."""
    out = np.zeros_like(s)
    for lam in wavelengths:
        out += np.sin(2 * np.pi * s / lam + rng.uniform(0, 2 * np.pi)) * rng.uniform(0.5, 1.0)
    return amp * out / np.sqrt(len(wavelengths) / 2 * 0.58)


def make_world(scale: float = 1.0, seed: int = 0, shared: float = 0.0) -> dict:
    """Camera, fused frame poses with priors, tracks (TRACKS rows) and the truth of an orchard traversal.

    ``shared``: this many apples per face apple more (drawn from their own random stream, so that the world
    without them is unchanged) hang inside the wall's centre plane, within 3 cm of it, and are seen from both
    of its corridors. Each corridor's pass gives such an apple its own track (the two landmarks of one apple
    that the refine stage's cross-side closures hold together); ``closure_tracks (K, 2)`` pairs their ids."""
    from scipy.spatial.transform import Rotation

    from schemas import georef as gs
    from schemas import perception as ps
    from schemas import sensors as ss
    from schemas.types import matrix_to_quat

    rng = np.random.default_rng(seed)
    n, passes, spacing, lane, turn_r = int(round(11307 * scale)), 8, 0.062, 3.5, 1.75
    wall = (n * spacing - (passes - 1) * np.pi * turn_r) / passes
    s = np.arange(n) * spacing
    seg = wall + np.pi * turn_r
    p = np.minimum((s // seg).astype(int), passes - 1)
    loc = s - p * seg
    row = loc <= wall
    east = p % 2 == 0
    a = np.clip((loc - wall) / turn_r, 0, np.pi)
    y0 = p * lane + turn_r
    x_turn = np.where(east, wall, 0.0) + np.where(east, 1, -1) * turn_r * np.sin(a)
    x = np.where(row, np.where(east, loc, wall - loc), x_turn)
    y = np.where(row, y0, y0 + turn_r * (1 - np.cos(a)))
    C = np.stack([x, y, np.full(n, 1.5)], 1)
    head = np.where(row, np.where(east, 0.0, np.pi), np.where(east, a, np.pi + a))
    fwd = np.stack([np.cos(head), np.sin(head), np.zeros(n)], 1)
    left = np.stack([-np.sin(head), np.cos(head), np.zeros(n)], 1)
    R = np.stack([fwd, np.tile([0.0, 0.0, -1.0], (n, 1)), left], 2)  # optical x = forward, y = down, z = left

    # apples on the near faces of the walls each pass looks at (walls at 3.5 + 7k m, seen from both sides)
    walls = lane + 2 * lane * np.arange(passes // 2)
    per_face = int(round(wall * 15.3))
    apples, face_of = [], []
    for k, wy in enumerate(walls):
        for side in (-1, 1):
            xa = rng.uniform(0, wall, per_face)
            ya = wy + side * rng.uniform(0.0, 0.25, per_face)
            za = rng.uniform(0.9, 2.1, per_face)
            apples.append(np.stack([xa, ya, za], 1))
            face_of.append(np.full(per_face, 2 * k + (side > 0)))
    A = np.concatenate(apples)
    face = np.concatenate(face_of)
    n_face = len(A)
    if shared > 0:
        srng = np.random.default_rng([seed, 1])
        k_sh = int(round(2 * per_face * shared))
        S = [np.stack([srng.uniform(0, wall, k_sh), wy + srng.uniform(-0.03, 0.03, k_sh),
                       srng.uniform(0.9, 2.1, k_sh)], 1) for wy in walls]
        A = np.concatenate([A] + S)
        face = np.concatenate([face] + [np.full(k_sh, 2 * k) for k in range(len(walls))])
    both = np.arange(len(A)) >= n_face

    rows = {k: [] for k in ("track_id", "frame_id", "u_px", "v_px", "x1_px", "y1_px", "x2_px", "y2_px")}
    for f0 in range(0, n, 256):
        f1 = min(n, f0 + 256)
        Xc = np.einsum("fji,faj->fai", R[f0:f1], A[None] - C[f0:f1, None])
        z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = FX * Xc[..., 0] / z + CX
            v = FX * Xc[..., 1] / z + CY
        # a face is seen from its own side only: the camera and the apple on the same side of the wall centre
        wall_y = walls[face // 2]
        same = np.sign(C[f0:f1, 1, None] - wall_y[None]) == np.where(face % 2 == 1, 1, -1)[None]
        same |= both[None]
        vis = (z > 0.3) & (z < 5.0) & (u > 5) & (u < W - 5) & (v > 5) & (v < H - 5) & same
        vis &= rng.random(vis.shape) > 0.15  # leaf occlusion
        fi, ai = np.nonzero(vis)
        r = 0.04 * FX / z[fi, ai]
        uu = u[fi, ai] + rng.normal(0, PIXEL_SIGMA, len(fi))
        vv = v[fi, ai] + rng.normal(0, PIXEL_SIGMA, len(fi))
        # an apple seen from both corridors: one track per corridor (north of its wall: the odd id)
        north = C[f0 + fi, 1] > wall_y[ai]
        rows["track_id"].append(np.where(both[ai], n_face + 2 * (ai - n_face) + north, ai))
        rows["frame_id"].append(fi + f0)
        rows["u_px"].append(uu)
        rows["v_px"].append(vv)
        rows["x1_px"].append(uu - r)
        rows["y1_px"].append(vv - r)
        rows["x2_px"].append(uu + r)
        rows["y2_px"].append(vv + r)
    cols = {k: np.concatenate(v) for k, v in rows.items()}
    m = len(cols["track_id"])
    tracks = ps.TRACKS.table({**cols, "visible": np.ones(m, bool), "source": ["detected"] * m})

    # fused poses: truth with smooth residual error; GNSS priors: truth + white noise
    dpos = np.stack([_smooth(rng, s, 0.15), _smooth(rng, s, 0.15), _smooth(rng, s, 0.05)], 1)
    drot = np.stack([_smooth(rng, s, np.radians(0.7)), _smooth(rng, s, np.radians(0.7)),
                     _smooth(rng, s, np.radians(1.5))], 1)
    Rf = Rotation.from_rotvec(drot).as_matrix() @ R
    Cf = C + dpos
    prior = C + rng.normal(0, PRIOR_SIGMA, C.shape)
    q = matrix_to_quat(Rf)
    frame_poses = gs.FRAME_POSES.table({
        "frame_id": np.arange(n), "stamp_ns": np.arange(n) * 33_333_333,
        "x_m": Cf[:, 0], "y_m": Cf[:, 1], "z_m": Cf[:, 2], "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
        "prior_x_m": prior[:, 0], "prior_y_m": prior[:, 1], "prior_z_m": prior[:, 2]})
    camera = ss.CAMERA.table({"camera_frame": ["cam"], "width_px": [W], "height_px": [H], "fx_px": [FX],
                              "fy_px": [FX], "cx_px": [CX], "cy_px": [CY], "distortion_model": ["none"],
                              "distortion": [[]]})
    sh = np.arange(len(A) - n_face)
    return {"tracks": tracks, "frame_poses": frame_poses, "camera": camera, "true_R": R, "true_C": C, "apples": A,
            "closure_tracks": np.stack([n_face + 2 * sh, n_face + 2 * sh + 1], 1)}


# ---------------------------------------------------------------- problem files


def build_problem_file(path: Path, scale: float, seed: int, shared: float = 0.0) -> dict:
    """World -> triangulate stage -> refine Problem, saved as ``.npz`` with the track pairs of the apples seen
    from both corridors (``closure_tracks``); returns timings and sizes."""
    from stages.refine.problem import build_problem
    from stages.triangulate import TriangulateConfig, triangulate

    t0 = time.perf_counter()
    w = make_world(scale, seed, shared)
    t1 = time.perf_counter()
    tri = triangulate(w["tracks"], w["frame_poses"], w["camera"], config=TriangulateConfig())
    t2 = time.perf_counter()
    p, _ = build_problem(w["frame_poses"], w["camera"], tri["landmarks_init"], tri["observations_init"], inliers_only=False)
    arrays = {k: getattr(p, k) for k in ("frame_id", "stamp_ns", "R", "t", "prior", "landmark_id", "point",
                                         "obs_frame", "obs_landmark", "uv")}
    i = p.intrinsics
    np.savez(path, **arrays, K=np.array([i.fx, i.fy, i.cx, i.cy, i.width, i.height]), true_R=w["true_R"],
             true_C=w["true_C"], closure_tracks=w["closure_tracks"])
    return {"world_s": t1 - t0, "triangulate_s": t2 - t1, "frames": p.n_frames, "landmarks": p.n_landmarks,
            "observations": len(p.obs_frame), "tracks": tri["triangulate_report"]["tracks"],
            "closure_track_pairs": len(w["closure_tracks"])}


def load_problem(path: Path):
    from schemas.types import Intrinsics
    from stages.refine.problem import Problem

    z = np.load(path)
    K = z["K"]
    intr = Intrinsics(float(K[0]), float(K[1]), float(K[2]), float(K[3]), int(K[4]), int(K[5]))
    return Problem(intr, *(z[k] for k in ("frame_id", "stamp_ns", "R", "t", "prior", "landmark_id", "point",
                                          "obs_frame", "obs_landmark", "uv")))


def reduce(p):
    """The shared reduced problem: frames with >= 3 observations and a prior, landmarks with >= 2 observations
    in them (repeated until stable), so that every variable is determined by its own factors."""
    from stages.refine.problem import Problem

    keep_o = np.ones(len(p.obs_frame), bool)
    while True:
        fo = np.bincount(p.obs_frame[keep_o], minlength=p.n_frames)
        lo = np.bincount(p.obs_landmark[keep_o], minlength=p.n_landmarks)
        fk = (fo >= 3) & np.isfinite(p.prior).all(1)
        lk = lo >= 2
        new = keep_o & fk[p.obs_frame] & lk[p.obs_landmark]
        if np.array_equal(new, keep_o):
            break
        keep_o = new
    fmap = np.cumsum(fk) - 1
    lmap = np.cumsum(lk) - 1
    return Problem(p.intrinsics, p.frame_id[fk], p.stamp_ns[fk], p.R[fk], p.t[fk], p.prior[fk], p.landmark_id[lk],
                   p.point[lk], fmap[p.obs_frame[keep_o]], lmap[p.obs_landmark[keep_o]], p.uv[keep_o])


def reduced_cost(p, R: np.ndarray, t: np.ndarray, X: np.ndarray) -> float:
    """0.5 * (sum of squared pixel residuals + sum of squared whitened position-prior residuals)."""
    i = p.intrinsics
    Xc = np.einsum("nji,nj->ni", R[p.obs_frame], X[p.obs_landmark] - t[p.obs_frame])
    u = i.fx * Xc[:, 0] / Xc[:, 2] + i.cx
    v = i.fy * Xc[:, 1] / Xc[:, 2] + i.cy
    e = np.sum((u - p.uv[:, 0]) ** 2 + (v - p.uv[:, 1]) ** 2)
    d = np.sum((t - p.prior) ** 2) / REDUCED_PRIOR_SIGMA ** 2
    return 0.5 * float(e + d)


# ---------------------------------------------------------------- children (one solver per process)


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def synthetic_imu(R_wc: np.ndarray, stamp_ns: np.ndarray, rate_hz: float = 200.0):
    """Noise-free IMU samples (IMU axes = camera axes) of a camera turning at a constant rate between frames:
    the inputs of the refine stage's IMU factors for ``--imu``."""
    from scipy.spatial.transform import Rotation

    from stages.refine.imu_align import ImuStream

    period = int(1e9 / rate_hz)
    s = np.arange(stamp_ns[0], stamp_ns[-1] + 2 * period, period, dtype=np.int64)
    w = Rotation.from_matrix(np.einsum("nji,njk->nik", R_wc[:-1], R_wc[1:])).as_rotvec() / (
        np.diff(stamp_ns)[:, None] / 1e9)
    k = np.clip(np.searchsorted(stamp_ns, s, side="right") - 1, 0, len(stamp_ns) - 2)
    R = Rotation.from_matrix(R_wc[k]) * Rotation.from_rotvec(w[k] * ((s - stamp_ns[k]) / 1e9)[:, None])
    return ImuStream(s, R.as_quat(), w[k])


def child_gtsam(solver: str, problem: Path, graph_kind: str, overrides: dict) -> dict:
    from stages.refine.config import RefineConfig
    from stages.refine.graph import assemble, paper_graph, projection_factors, translation_priors
    from stages.refine.solvers import SOLVERS
    from stages.refine.state import extract

    p = load_problem(problem)
    cfg = RefineConfig(solver=solver, **overrides)
    t0 = time.perf_counter()
    extra_out: dict = {}
    if graph_kind == "reduced":
        p = reduce(p)
        g = assemble(p, {"projection": projection_factors(p, 1.0, None),
                         "position_prior": translation_priors(p, REDUCED_PRIOR_SIGMA)})
    elif graph_kind == "paper-imu":  # the stage's graph after its first solve, with the IMU factors
        from stages.refine.graph import pose_key
        from stages.refine.imu_factors import attitude_factors, gyro_factors

        imu = synthetic_imu(np.load(problem)["true_R"][p.frame_id], p.stamp_ns)
        f, arrival, _ = gyro_factors(p.R, p.t, p.stamp_ns, imu, np.eye(3), np.zeros(3), cfg.imu, pose_key)
        extra = {"imu_gyro": (f, arrival), "imu_attitude": attitude_factors(p.stamp_ns, imu, np.eye(3), cfg.imu,
                                                                            pose_key)}
        g = paper_graph(p, cfg.model_copy(update={"first_pose_rotation_sigma_deg": cfg.imu.gauge_rotation_sigma_deg,
                                                  "first_pose_translation_sigma_m": cfg.imu.gauge_translation_sigma_m}),
                        None, extra)
    elif graph_kind == "paper-closures":  # the stage's alignment round: solve, marginals, closures, solve again
        g, extra_out = closure_graph(p, cfg, np.load(problem)["closure_tracks"])
    else:
        g = paper_graph(p, cfg)
    build_s = time.perf_counter() - t0
    w0, c0 = time.perf_counter(), time.process_time()
    res = SOLVERS.lookup(solver)(g, cfg)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    out = {"solver": solver, "graph": graph_kind, **overrides, **extra_out,
           "build_s": build_s, "wall_s": wall, "cpu_s": cpu,
           "iterations": res.iterations, "converged": res.converged, "gtsam_initial": res.initial_error,
           "gtsam_final": res.final_error, "frames": p.n_frames, "landmarks": p.n_landmarks,
           "factors": int(g.graph.size()), **{f"phase_{k}": v for k, v in res.phases.items()}}
    s = extract(res.values, p.n_frames, p.n_landmarks)
    if graph_kind == "reduced":
        out["cost_initial"] = reduced_cost(p, p.R, p.t, p.point)
        out["cost_final"] = reduced_cost(p, s.R, s.t, s.X)
    else:
        from stages.refine.covariance import landmark_covariances

        z = np.load(problem)
        out["pose_rmse_before_m"] = float(np.sqrt(np.mean(np.sum((p.t - z["true_C"][p.frame_id]) ** 2, 1))))
        out["pose_rmse_after_m"] = float(np.sqrt(np.mean(np.sum((s.t - z["true_C"][p.frame_id]) ** 2, 1))))
        m0 = time.perf_counter()
        cov = landmark_covariances(g, res.values)
        out["marginals_s"] = time.perf_counter() - m0
        out["marginal_sigma_median_m"] = float(np.median(np.sqrt(np.trace(cov, axis1=1, axis2=2) / 3)))
    out["peak_rss_mb"] = _peak_rss_mb()
    return out


def closure_graph(p, cfg, closure_tracks: np.ndarray):
    """The paper graph with the refine stage's cross-side closures, built as its alignment round builds them:
    an LM solve of the paper graph, the landmark marginals there, one closure per apple seen from both
    corridors (both tracks triangulated; the bench's world knows the pairs, which the stage finds by
    :func:`stages.refine.pairing.find_cross_side`) with the summed covariance and the stage's Cauchy loss, and
    the graph again with them, starting where the first solve ended (``refine.warm_start``)."""
    from dataclasses import replace

    from stages.refine.covariance import landmark_covariances
    from stages.refine.graph import Closures, initial_values, paper_graph
    from stages.refine.solvers import SOLVERS
    from stages.refine.state import extract

    t0 = time.perf_counter()
    g0 = paper_graph(p, cfg)
    first = SOLVERS.lookup("lm")(g0, cfg)
    cov = landmark_covariances(g0, first.values)
    row = {int(k): i for i, k in enumerate(p.landmark_id.tolist())}
    pairs = np.array([(row[a], row[b]) for a, b in closure_tracks.tolist() if a in row and b in row],
                     np.int64).reshape(-1, 2)
    closures = Closures(pairs, cov[pairs[:, 0]] + cov[pairs[:, 1]], cfg.association.cross_side.closure_loss_k)
    s = extract(first.values, p.n_frames, p.n_landmarks)
    g = paper_graph(p, cfg, closures)
    g = replace(g, initial=initial_values(replace(p, R=s.R, t=s.t, point=s.X)))
    return g, {"closures": len(pairs), "first_solve_and_marginals_s": time.perf_counter() - t0}


PER_FRAME = ("isam2-incremental", "isam2-fixed-lag")
"""solvers that add the graph frame by frame, which the reduced problem cannot feed"""

CERES_VARIANTS = {"ceres": "forced", "ceres-defaults": "defaults", "ceres-wide-trust": "wide"}
"""bench solver name -> child mode: direct sparse Schur forced (the fair settings), pycolmap's defaults
(iterative Schur above 1,000 images), forced plus an initial trust region of 1e16 (LM starting close to
Gauss-Newton, as GTSAM's lambda 1e-5 does)"""


def child_ceres(problem: Path, mode: str) -> dict:
    import pycolmap

    p = reduce(load_problem(problem))
    i = p.intrinsics
    t0 = time.perf_counter()
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(pycolmap.Camera(model="PINHOLE", width=i.width, height=i.height,
                                                    params=[i.fx, i.fy, i.cx, i.cy], camera_id=1))
    order = np.argsort(p.obs_frame, kind="stable")
    cut = np.searchsorted(p.obs_frame[order], np.arange(p.n_frames + 1))
    point2d_idx = np.empty(len(order), np.int64)
    priors = []
    for f in range(p.n_frames):
        rows = order[cut[f]:cut[f + 1]]
        point2d_idx[rows] = np.arange(len(rows))
        img = pycolmap.Image(name=str(f), keypoints=p.uv[rows], camera_id=1, image_id=f + 1)
        Rcw = p.R[f].T
        rec.add_image_with_trivial_frame(img, pycolmap.Rigid3d(pycolmap.Rotation3d(Rcw), -Rcw @ p.t[f]))
        priors.append(pycolmap.PosePrior(position=p.prior[f], position_covariance=np.eye(3) * REDUCED_PRIOR_SIGMA ** 2,
                                         coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                                         corr_data_id=rec.image(f + 1).data_id))
    lorder = np.argsort(p.obs_landmark, kind="stable")
    lcut = np.searchsorted(p.obs_landmark[lorder], np.arange(p.n_landmarks + 1))
    pid = np.empty(p.n_landmarks, np.int64)
    for j in range(p.n_landmarks):
        rows = lorder[lcut[j]:lcut[j + 1]]
        tr = pycolmap.Track()
        for r in rows.tolist():
            tr.add_element(int(p.obs_frame[r]) + 1, int(point2d_idx[r]))
        pid[j] = rec.add_point3D(p.point[j], tr)
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = False
    opts.refine_principal_point = False
    opts.refine_extra_params = False
    opts.refine_sensor_from_rig = False
    opts.print_summary = False
    so = opts.ceres.solver_options
    so.function_tolerance = 1e-5
    so.num_threads = 2
    so.max_num_iterations = 100
    if mode in ("forced", "wide"):
        opts.ceres.max_num_images_direct_sparse_cpu_solver = p.n_frames + 1
    if mode == "wide":
        so.initial_trust_region_radius = 1e16
    cfg = pycolmap.BundleAdjustmentConfig()
    for f in range(p.n_frames):
        cfg.add_image(f + 1)
    cfg.set_constant_cam_intrinsics(1)
    build_s = time.perf_counter() - t0
    w0, c0 = time.perf_counter(), time.process_time()
    ba = pycolmap.create_pose_prior_bundle_adjuster(opts, pycolmap.PosePriorBundleAdjustmentOptions(), cfg,
                                                    priors, rec)
    summary = ba.solve()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    R = np.empty((p.n_frames, 3, 3))
    t = np.empty((p.n_frames, 3))
    for f in range(p.n_frames):
        cw = rec.image(f + 1).cam_from_world()
        Rcw = cw.rotation.matrix()
        R[f], t[f] = Rcw.T, -Rcw.T @ cw.translation
    X = np.stack([rec.point3D(int(k)).xyz for k in pid])
    cs = summary.ceres_summary
    name = {v: k for k, v in CERES_VARIANTS.items()}[mode]
    return {"solver": name, "graph": "reduced", "build_s": build_s,
            "wall_s": wall, "cpu_s": cpu, "iterations": int(cs.num_successful_steps + cs.num_unsuccessful_steps),
            "converged": str(cs.termination_type).split(".")[-1] == "CONVERGENCE", "termination": cs.message,
            "linear_solver": str(cs.linear_solver_type_used), "linear_solver_s": cs.linear_solver_time_in_seconds,
            "frames": p.n_frames, "landmarks": p.n_landmarks, "cost_initial": reduced_cost(p, p.R, p.t, p.point),
            "cost_final": reduced_cost(p, R, t, X), "ceres_final": float(cs.final_cost),
            "peak_rss_mb": _peak_rss_mb()}


# ---------------------------------------------------------------- the twin's demo run


def mot_tracks(gt_txt: Path):
    """TRACKS rows from the considered rows of a MOTChallenge truth file: frame_id = frame - 1, the box centre,
    visible."""
    from schemas import perception as ps
    from stages.common.mot import read_mot_truth

    a = read_mot_truth(gt_txt)
    x, y, w, h = a[:, 2], a[:, 3], a[:, 4], a[:, 5]
    n = len(a)
    return ps.TRACKS.table({"track_id": a[:, 1].astype(np.int64), "frame_id": a[:, 0].astype(np.int64) - 1,
                            "u_px": x + w / 2, "v_px": y + h / 2, "x1_px": x, "y1_px": y, "x2_px": x + w,
                            "y2_px": y + h, "visible": np.ones(n, bool), "source": ["detected"] * n})


def _lidar_inputs(parts: dict[str, list], tables: dict) -> dict:
    """The ingested LiDAR chunks (whole scans each) as one lazy table in a temporary folder (removed at exit; the
    twin's folder is left as it is), with /tf_static."""
    import atexit
    import shutil
    import tempfile

    import pyarrow.parquet as pq

    from schemas.sensors import LIDAR
    from schemas.table import TableRef

    tmp = Path(tempfile.mkdtemp(prefix="bench-refine-lidar-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    path = tmp / "lidar.parquet"
    with pq.ParquetWriter(str(path), LIDAR.arrow()) as w:
        for chunk in parts["lidar"]:
            w.write_table(LIDAR.validate(chunk))
    return {"lidar": TableRef(str(path), LIDAR), "transforms": tables.get("transforms"),
            "sensor_frames": tables.get("sensor_frames")}


def run_demo(folder: Path, solver: str, georef_overrides: dict | None = None,
             refine_overrides: dict | None = None, imu: bool = True) -> dict:
    """ingest -> georef (ENU origin and GNSS lever arm from the scene) -> truth tracks -> triangulate -> refine
    with evaluation; ``imu``: the recording's IMU table goes to refine (its IMU factors, refine.imu), and its
    LiDAR scans and /tf_static with it (the ground that levels the camera-IMU rotation, refine.imu.ground_tilt)."""
    georef_overrides = georef_overrides or {}
    import pyarrow as pa

    from schemas.ground_truth import read_scene, truth_path
    from stages.georef import GeorefConfig, georef
    from stages.ingest import IngestConfig, ingest
    from stages.ingest.config import BagSource, SyntheticSource
    from stages.refine import RefineConfig, refine
    from stages.triangulate import TriangulateConfig, triangulate

    truth = folder / "truth"
    scene = read_scene(truth)
    bag = folder / scene["bag"]
    t0 = time.perf_counter()
    parts: dict[str, list] = {}
    for name, chunk in ingest([bag], config=IngestConfig(source=BagSource(paths=(str(bag),),
                                                                          topics=SyntheticSource().topics))):
        parts.setdefault(name, []).append(chunk)
    tables = {k: pa.concat_tables(v) for k, v in parts.items() if isinstance(v[0], pa.Table)}
    o = scene["origin"]
    geo = georef(tables["gnss"], tables["poses_fused"], tables["frame_index"],
                 config=GeorefConfig(origin_latitude_deg=o["latitude_deg"], origin_longitude_deg=o["longitude_deg"],
                                     origin_altitude_m=o["altitude_m"], lever_arm_m=tuple(scene["lever_arm_m"]),
                                     **georef_overrides))
    t1 = time.perf_counter()
    tracks = mot_tracks(truth_path(truth, "mot_gt"))
    tri = triangulate(tracks, geo["frame_poses"], tables["camera"], config=TriangulateConfig())
    t2 = time.perf_counter()
    ref = refine(geo["frame_poses"], tables["camera"], tri["landmarks_init"], tri["observations_init"], truth,
                 config=RefineConfig(solver=solver, **(refine_overrides or {})), georef=geo["georef"],
                 imu=tables.get("imu") if imu else None, tracks=tracks,
                 **(_lidar_inputs(parts, tables) if imu and parts.get("lidar") else {}))
    t3 = time.perf_counter()
    r = ref["refine_report"]
    # truth tracks carry their apple: MOT id = apple_id + 1, so landmark errors need no spatial matching
    from schemas.ground_truth import read_truth
    from stages.refine.diagnostics import distribution
    from stages.refine.evaluate import truth_to_run_enu

    apples = read_truth(truth, "apples")
    A = truth_to_run_enu(np.stack([apples.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1), scene,
                         geo["georef"].origin)
    lr = ref["landmarks_refined"]
    ids = lr.column("track_id").to_numpy()
    li = tri["landmarks_init"]
    pos = np.searchsorted(li.column("track_id").to_numpy(), ids)
    X0 = np.stack([li.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)[pos]
    X1 = np.stack([lr.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)
    by_id = {"initial": distribution(np.linalg.norm(X0 - A[ids - 1], axis=1)),
             "refined": distribution(np.linalg.norm(X1 - A[ids - 1], axis=1))}
    return {"ingest_georef_s": t1 - t0, "landmark_error_by_identity_m": by_id, "triangulate_s": t2 - t1, "refine_s": t3 - t2,
            "triangulate": {k: tri["triangulate_report"][k] for k in ("tracks", "accepted", "merged", "rejected")},
            "refine": {k: r[k] for k in ("problem", "converged", "iterations", "timing_s")},
            "reprojection_px": r["diagnostics"]["reprojection_px"],
            "pose_correction": r["diagnostics"]["pose_correction"],
            "between_residuals_after": r["diagnostics"]["between_residuals"]["after"],
            "georef_alignment_rms_m": al.residual_rms_m if (al := geo["georef"].alignment) is not None else None,
            "evaluation": r.get("evaluation")}


def print_demo(res: dict) -> None:
    rp, ev = res["reprojection_px"], res["evaluation"]
    print(f"georef alignment residual RMS: {res['georef_alignment_rms_m']} m")
    print(f"triangulate: {json.dumps(res['triangulate'])}")
    print(f"refine: {json.dumps(res['refine'])}")
    rows = [{"quantity": f"reprojection {k} [px]", "before": rp["before"].get(k), "after": rp["after"].get(k)}
            for k in ("mean", "median", "p90", "p95", "share_above_5_%", "share_above_10_%")]
    if ev and "skipped" not in ev:
        for k in ("median", "mean", "p90"):
            rows.append({"quantity": f"landmark error {k} [m]", "before": ev["landmarks"]["initial"]["error_m"].get(k),
                         "after": ev["landmarks"]["refined"]["error_m"].get(k)})
        rows.append({"quantity": "landmarks matched", "before": ev["landmarks"]["initial"]["matched"],
                     "after": ev["landmarks"]["refined"]["matched"]})
        bi = res["landmark_error_by_identity_m"]
        for k in ("median", "mean", "p90"):
            rows.append({"quantity": f"landmark error by track identity {k} [m] (n={bi['refined']['count']})",
                         "before": bi["initial"].get(k), "after": bi["refined"].get(k)})
        pr = ev["landmarks"]["paired"]
        for k in ("median", "mean", "p90"):
            rows.append({"quantity": f"paired landmark error {k} [m] (n={pr['landmarks']})",
                         "before": pr["initial_error_m"].get(k), "after": pr["refined_error_m"].get(k)})
        for part in ("translation_m", "rotation_deg"):
            for k in ("rmse", "mean", "max"):
                rows.append({"quantity": f"pose APE {part} {k} (evo)", "before": ev["poses"]["fused"][part][k],
                             "after": ev["poses"]["refined"][part][k]})
        c = ev["count"]
        print(f"count: {c['landmarks']} landmarks vs {c['true_apples_seen']} true apples labelled in >= "
              f"{c['min_frames']} frames (ratio {c['ratio']:.3f}; {c['true_apples']} apples in the block)")
    elif ev:
        print(f"evaluation skipped: {ev['skipped']}")
    print(_table(rows, ["quantity", "before", "after"]))


# ---------------------------------------------------------------- driver


def _run_child(args: list[str], timeout: float) -> dict:
    try:
        r = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": [f"did not finish within --timeout {timeout:g} s"], "args": args}
    if r.returncode != 0:
        return {"error": (r.stderr or r.stdout).strip().splitlines()[-1:] or ["failed"], "args": args}
    return json.loads(r.stdout.strip().splitlines()[-1])


def _table(rows: list[dict], cols: list[str]) -> str:
    def fmt(v):
        return f"{v:.6g}" if isinstance(v, float) else str(v)
    cells = [[fmt(r.get(c, "")) for c in cols] for r in rows]
    width = [max(len(c), *(len(x[k]) for x in cells)) for k, c in enumerate(cols)]
    line = "  ".join(c.ljust(w) for c, w in zip(cols, width))
    return "\n".join([line, "-" * len(line)] + ["  ".join(x.ljust(w) for x, w in zip(row, width)) for row in cells])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=1.0, help="fraction of the paper's 11,307 frames")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--solvers", nargs="+", default=["lm", "isam2-batch", "isam2-incremental", "ceres"],
                    help="lm, isam2-batch, isam2-incremental, isam2-fixed-lag, ceres (direct sparse forced), "
                         "ceres-defaults, ceres-wide-trust")
    ap.add_argument("--paper-graph", action="store_true", help="also solve the full paper graph (GTSAM solvers)")
    ap.add_argument("--imu", action="store_true", help="with --paper-graph: also the paper graph with the refine "
                    "stage's IMU factors (gyro and attitude, from noise-free samples of the true rotations)")
    ap.add_argument("--closures", type=float, default=0.0, metavar="SHARE",
                    help="with --paper-graph: also the paper graph with the stage's cross-side loop closures, on a "
                    "world with SHARE apples per face apple more seen from both corridors (0.1: 10 %%)")
    ap.add_argument("--variants", action="store_true", help="LM orderings and linear solvers on the reduced problem")
    ap.add_argument("--default", default="lm", help="the refine stage's default solver, compared with Ceres "
                    "(with --demo: the solver run)")
    ap.add_argument("--dir", type=Path, default=Path("/tmp/orchard-bench-refine"),
                    help="work folder; the generated problem is cached there as problem_s<scale>_seed<seed>.npz")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per-solver time limit [s]")
    ap.add_argument("--demo", type=Path, metavar="DIR", help="instead: evaluate on a twin run folder written by "
                    "`orchard sim demo --out DIR` (truth tracks, before/after refinement)")
    ap.add_argument("--georef", default="{}", help="with --demo: georef config overrides, JSON")
    ap.add_argument("--refine", default="{}", help="with --demo: refine config overrides, JSON")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.demo:
        import logging

        logging.basicConfig(level=logging.INFO, format="%(levelname).1s %(name)s: %(message)s")
        res = run_demo(a.demo, a.default, json.loads(a.georef), json.loads(a.refine))
        print_demo(res)
        return 0
    if a.child:
        kind, problem, *rest = a.child
        if kind == "ceres":
            out = child_ceres(Path(problem), rest[0])
        else:
            out = child_gtsam(rest[0], Path(problem), kind, json.loads(rest[1]) if len(rest) > 1 else {})
        print(json.dumps(out))
        return 0

    a.dir.mkdir(parents=True, exist_ok=True)
    tag = f"_shared{a.closures:g}" if a.closures > 0 else ""
    problem = a.dir / f"problem_s{a.scale:g}_seed{a.seed}{tag}.npz"
    if not problem.exists():
        info = build_problem_file(problem, a.scale, a.seed, a.closures)
        print(f"problem: {json.dumps(info)}")
    rows, notes = [], []
    for s in a.solvers:
        if s in PER_FRAME:
            notes.append(f"{s} is not run on the reduced problem: without between factors and landmark "
                         "priors a frame's update is under-determined (its pose sees only landmarks not yet "
                         "triangulated); it is timed on the paper graph (--paper-graph)")
            continue
        if s in CERES_VARIANTS:
            rows.append(_run_child(["--child", "ceres", str(problem), CERES_VARIANTS[s]], a.timeout))
        else:
            rows.append(_run_child(["--child", "reduced", str(problem), s], a.timeout))
        print(json.dumps(rows[-1]), flush=True)
    if a.variants:
        for ov in ({"ordering": "metis"}, {"ordering": "landmarks-first"}, {"linear_solver": "sequential-cholesky"},
                   {"linear_solver": "multifrontal-qr"}):
            rows.append(_run_child(["--child", "reduced", str(problem), "lm", json.dumps(ov)], a.timeout))
            rows[-1]["solver"] = "lm " + " ".join(f"{k}={v}" for k, v in ov.items())
            print(json.dumps(rows[-1]), flush=True)
    ok = [r for r in rows if "error" not in r]
    best = min((r["cost_final"] for r in ok), default=float("nan"))
    for r in ok:
        r["cost_vs_best_%"] = 100.0 * (r["cost_final"] - best) / best
    print("\nreduced problem (projection sigma 1 px + position priors sigma "
          f"{REDUCED_PRIOR_SIGMA} m): {ok[0]['frames'] if ok else 0} frames, "
          f"{ok[0]['landmarks'] if ok else 0} landmarks")
    print(_table(ok, ["solver", "wall_s", "cpu_s", "iterations", "converged", "cost_initial", "cost_final",
                      "cost_vs_best_%", "peak_rss_mb", "build_s"]))
    ours = next((r for r in ok if r["solver"] == a.default), None)
    ceres = next((r for r in ok if r["solver"] == "ceres"), None)
    if ours and ceres:
        print(f"\n{a.default} vs Ceres (direct sparse): wall {ceres['wall_s'] / ours['wall_s']:.2f}x faster, "
              f"cpu {ceres['cpu_s'] / ours['cpu_s']:.2f}x, final cost difference "
              f"{100 * (ours['cost_final'] - ceres['cost_final']) / ceres['cost_final']:+.4f} %, "
              f"peak RSS {ours['peak_rss_mb']:.0f} MB")
    if a.paper_graph:
        full = []
        for s in [x for x in a.solvers if x not in CERES_VARIANTS]:
            kinds = ["paper"] + ["paper-imu"] * a.imu + ["paper-closures"] * (a.closures > 0 and s not in PER_FRAME)
            for kind in kinds:
                full.append(_run_child(["--child", kind, str(problem), s], a.timeout))
                print(json.dumps(full[-1]), flush=True)
        done = [r for r in full if "error" not in r]
        for r in done:
            ref = next((x for x in done if x["solver"] == "lm" and x["graph"] == r["graph"]), None)
            if ref is not None:
                r["cost_vs_lm_%"] = 100.0 * (r["gtsam_final"] - ref["gtsam_final"]) / ref["gtsam_final"]
        print("\npaper graph (Huber projection, between, ENU priors, gauge, landmark priors), every final state "
              "scored by GTSAM's error of this graph; Ceres is not in it: pycolmap's bundle adjuster has no "
              "between factors, landmark priors or full-covariance pose priors, so it runs the reduced problem "
              "only (the table above):")
        print(_table(done, ["solver", "graph", "factors", "closures", "wall_s", "cpu_s", "iterations", "converged",
                            "gtsam_initial", "gtsam_final", "cost_vs_lm_%", "pose_rmse_before_m",
                            "pose_rmse_after_m", "marginals_s", "peak_rss_mb", "build_s"]))
        print("(peak_rss_mb is the child's: the graph, the solve and the landmark marginals after it; for "
              "paper-closures also the first LM solve and its marginals, which make the closures)")
    for n in notes:
        print(f"note: {n}")
    for r in rows:
        if "error" in r:
            print(f"failed: {r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
