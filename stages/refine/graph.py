"""The paper's factor graph (section 3.9.1) built from a :class:`Problem`.

Variables: ``x<i>`` the camera-to-ENU ``Pose3`` of frame row ``i`` (optical frame, as GTSAM's pinhole
camera expects), ``l<j>`` the ENU ``Point3`` of landmark row ``j``. Each factor has an *arrival* frame:
the frame at which an online (per-frame) solver can first add it.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from stages.refine.config import RefineConfig
from stages.refine.gnss import PriorSigmas, prior_sigmas
from stages.refine.gnss import loss as gnss_loss
from stages.refine.problem import Problem


def pose_key(i: int) -> int:
    return gtsam.symbol("x", int(i))


def landmark_key(j: int) -> int:
    return gtsam.symbol("l", int(j))


@dataclass
class Graph:
    """Factors ordered by arrival frame, the initial values, and for every landmark the frame at which
    it enters (its first factor). ``kinds`` counts factors per kind; ``n_frames`` pose variables."""

    graph: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    arrival: np.ndarray
    landmark_arrival: np.ndarray
    kinds: dict[str, int]
    n_frames: int


def _noise(sigmas: np.ndarray, huber_k: float | None) -> gtsam.noiseModel.Base:
    base = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, float))
    if huber_k is None:
        return base
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(huber_k), base)


def _pose(R: np.ndarray, t: np.ndarray) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3(R), np.asarray(t, float))


def _pose_sigmas(rot_deg: float, trans_m: float) -> np.ndarray:
    # GTSAM's Pose3 tangent space is (rotation, translation)
    return np.r_[np.full(3, np.radians(rot_deg)), np.full(3, trans_m)]


def projection_factors(p: Problem, sigma_px: float, huber_k: float | None) -> tuple[list, np.ndarray]:
    """One ``GenericProjectionFactorCal3_S2`` per observation; arrives with its frame."""
    K = gtsam.Cal3_S2(p.intrinsics.fx, p.intrinsics.fy, 0.0, p.intrinsics.cx, p.intrinsics.cy)
    noise = _noise(np.full(2, sigma_px), huber_k)
    f = [gtsam.GenericProjectionFactorCal3_S2(uv, noise, pose_key(i), landmark_key(j), K)
         for uv, i, j in zip(p.uv, p.obs_frame.tolist(), p.obs_landmark.tolist())]
    return f, p.obs_frame.copy()


def between_factors(p: Problem, sigma_t: float, sigma_r_deg: float) -> tuple[list, np.ndarray]:
    """``BetweenFactorPose3`` from each frame to the next, measured on the fused trajectory; sigmas widen by
    the square root of the frame-id gap (a random walk over the frames without a pose)."""
    if p.n_frames < 2:
        return [], np.zeros(0, np.int64)
    gap = np.sqrt(np.maximum(np.diff(p.frame_id), 1)).astype(float)
    base = _pose_sigmas(sigma_r_deg, sigma_t)
    Rrel = np.einsum("nji,njk->nik", p.R[:-1], p.R[1:])
    trel = np.einsum("nji,nj->ni", p.R[:-1], p.t[1:] - p.t[:-1])
    f = [gtsam.BetweenFactorPose3(pose_key(i), pose_key(i + 1), _pose(Rrel[i], trel[i]), _noise(base * gap[i], None))
         for i in range(p.n_frames - 1)]
    return f, np.arange(1, p.n_frames)


def enu_priors(p: Problem, sigmas: PriorSigmas, sigma_r_deg: float,
               loss: gtsam.noiseModel.mEstimator.Base | None) -> tuple[list, np.ndarray]:
    """``PriorFactorPose3`` at (fused rotation, ENU prior translation) for every frame row of ``sigmas``, with
    its ENU translation sigmas (:mod:`stages.refine.gnss`) and rotation sigma ``sigma_r_deg`` (180 deg: the
    translation only, paper eq. 23), under ``loss``. GTSAM measures a Pose3 prior's translation error in the
    pose's frame, so the ENU covariance enters rotated, ``R^T diag(sh^2, sh^2, su^2) R``."""
    var_rot = np.radians(sigma_r_deg) ** 2
    factors = []
    for i, s in zip(sigmas.rows.tolist(), sigmas.sigma):
        R = p.R[i]
        cov = np.zeros((6, 6))
        cov[:3, :3] = var_rot * np.eye(3)
        cov[3:, 3:] = R.T @ np.diag([s[0] ** 2, s[0] ** 2, s[1] ** 2]) @ R
        noise = gtsam.noiseModel.Gaussian.Covariance(cov)
        if loss is not None:
            noise = gtsam.noiseModel.Robust.Create(loss, noise)
        factors.append(gtsam.PriorFactorPose3(pose_key(i), _pose(R, p.prior[i]), noise))
    return factors, sigmas.rows


def translation_priors(p: Problem, sigma_t: float) -> tuple[list, np.ndarray]:
    """Translation-only ENU priors (``GPSFactor``): the pose position prior of the reduced benchmark problem."""
    rows = np.flatnonzero(np.isfinite(p.prior).all(1))
    noise = gtsam.noiseModel.Isotropic.Sigma(3, sigma_t)
    return [gtsam.GPSFactor(pose_key(i), p.prior[i], noise) for i in rows.tolist()], rows


def landmark_priors(p: Problem, sigma_m: float, arrival: np.ndarray) -> tuple[list, np.ndarray]:
    """``PriorFactorPoint3`` at each landmark's DLT point; arrives with the landmark."""
    noise = gtsam.noiseModel.Isotropic.Sigma(3, sigma_m)
    return [gtsam.PriorFactorPoint3(landmark_key(j), p.point[j], noise) for j in range(p.n_landmarks)], arrival


def first_seen(p: Problem) -> np.ndarray:
    """Frame row of each landmark's first observation (0 for a landmark without observations)."""
    out = np.full(p.n_landmarks, p.n_frames, np.int64)
    np.minimum.at(out, p.obs_landmark, p.obs_frame)
    return np.where(out == p.n_frames, 0, out)


def initial_values(p: Problem) -> gtsam.Values:
    """Fused poses and DLT points."""
    v = gtsam.Values()
    for i in range(p.n_frames):
        v.insert(pose_key(i), _pose(p.R[i], p.t[i]))
    for j in range(p.n_landmarks):
        v.insert(landmark_key(j), p.point[j])
    return v


def assemble(p: Problem, groups: dict[str, tuple[list, np.ndarray]]) -> Graph:
    """A :class:`Graph` from named factor groups, factors sorted by arrival (stable within a frame)."""
    factors = [f for fs, _ in groups.values() for f in fs]
    arrival = np.concatenate([a for _, a in groups.values()]) if groups else np.zeros(0, np.int64)
    g = gtsam.NonlinearFactorGraph()
    for k in np.argsort(arrival, kind="stable").tolist():
        g.add(factors[k])
    return Graph(g, initial_values(p), np.sort(arrival, kind="stable"), first_seen(p),
                 {name: len(fs) for name, (fs, _) in groups.items()}, p.n_frames)


@dataclass(frozen=True)
class Closures:
    """Landmark pairs ``(K, 2)`` (rows) held together, each with a covariance ``(K, 3, 3)`` [m^2] of their
    difference, under a Cauchy loss of threshold ``loss_k`` [sigma]."""

    pairs: np.ndarray
    cov: np.ndarray
    loss_k: float


def closure_factors(p: Problem, closures: Closures) -> tuple[list, np.ndarray]:
    """A ``BetweenFactorPoint3`` of zero offset between the two landmarks of each closure (one apple seen from
    two passes), with the closure's covariance under a Cauchy loss: a wrong pair is an outlier the loss lets
    go. Arrives with the later landmark."""
    loss = gtsam.noiseModel.mEstimator.Cauchy.Create(closures.loss_k)
    seen = first_seen(p)
    f = [gtsam.BetweenFactorPoint3(landmark_key(a), landmark_key(b), np.zeros(3),
                                   gtsam.noiseModel.Robust.Create(loss, gtsam.noiseModel.Gaussian.Covariance(c)))
         for (a, b), c in zip(closures.pairs.tolist(), closures.cov)]
    return f, np.maximum(seen[closures.pairs[:, 0]], seen[closures.pairs[:, 1]]) if len(f) else np.zeros(0, np.int64)


def paper_graph(p: Problem, config: RefineConfig, closures: Closures | None = None,
                extra: dict[str, tuple[list, np.ndarray]] | None = None) -> Graph:
    """Projection, between, ENU prior, first-pose gauge and landmark prior factors (Table 2 sigmas), the
    landmark closures when given, and ``extra`` factor groups (the IMU's, :mod:`stages.refine.imu_factors`)."""
    groups = {
        "projection": projection_factors(p, config.reprojection_sigma_px,
                                         config.huber_k if config.robust_reprojection else None),
        "between": between_factors(p, config.between_translation_sigma_m, config.between_rotation_sigma_deg),
        "enu_prior": enu_priors(p, prior_sigmas(p, config), config.enu_rotation_sigma_deg, gnss_loss(config.gnss)),
    }
    if p.n_frames:
        gauge = _noise(_pose_sigmas(config.first_pose_rotation_sigma_deg, config.first_pose_translation_sigma_m), None)
        groups["gauge"] = ([gtsam.PriorFactorPose3(pose_key(0), _pose(p.R[0], p.t[0]), gauge)], np.zeros(1, np.int64))
    groups["landmark_prior"] = landmark_priors(p, config.landmark_prior_sigma_m, first_seen(p))
    if closures is not None and len(closures.pairs):
        groups["landmark_closure"] = closure_factors(p, closures)
    groups.update({k: v for k, v in (extra or {}).items() if v[0]})
    return assemble(p, groups)
