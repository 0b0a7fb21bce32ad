"""The IMU in the refinement: camera-IMU alignment, gyro factors over a headland arc, attitude factors."""

from __future__ import annotations

import gtsam
import numpy as np
import pyarrow as pa
import pytest
from scipy.spatial.transform import Rotation

from stages.refine import RefineConfig, refine
from stages.refine.config import ImuConfig
from stages.refine.graph import pose_key
from stages.refine.imu import imu_factors
from stages.refine.imu_align import align_camera_imu, window_rates
from stages.refine.imu_factors import attitude_factors, gyro_factors, gyro_sigma
from tests.worlds.imu import drive, imu_table
from tests.worlds.refine import perturbed_world


def angle(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angle of ``A B^T`` [rad], per matrix."""
    return np.linalg.norm(Rotation.from_matrix(np.einsum("...ij,...kj->...ik", A, B)).as_rotvec(), axis=-1)


WINDOW = 5
"""alignment window in frames (0.5 s at 10 fps: the bounce's 0.7 and 1.1 Hz rates keep 81 and 57 % of
their amplitude in a window's mean)"""


def alignment_bound(d, a) -> tuple[float, float]:
    """Tolerances of the alignment's rotation [rad] and bias [rad/s] on exact poses. A window of T seconds
    averages T / dt samples of noise sd sigma_g: sigma_w = sigma_g sqrt(dt / T) per axis; over the drive's
    N = duration / T independent windows the rotation about an axis is off by sigma_w / (e sqrt(N)) with e
    the least principal excitation; a bias b turns a window's rotation vector by b T / 2 (the first-order
    term of the log of a product). Five sigma, plus that term. The bias is the mean rate difference: off by
    sigma_w / sqrt(N) (five sigma) plus the rotation's error times the mean camera rate."""
    T = WINDOW * (d.stamp_ns[1] - d.stamp_ns[0]) / 1e9
    duration = (d.stamp_ns[-1] - d.stamp_ns[0]) / 1e9
    sigma_w = d.noise_rad_s * np.sqrt(d.period_s / T)
    n = duration / T
    rot = 5 * sigma_w / (a.excitation_rad_s[-1] * np.sqrt(n)) + np.linalg.norm(d.bias) * T / 2
    cam, _, _ = window_rates(d.R_wc, d.stamp_ns, d.imu, WINDOW, 1.0)
    return rot, 5 * sigma_w / np.sqrt(n) + rot * np.linalg.norm(cam.mean(0))


@pytest.mark.parametrize("gravity", [False, True])
def test_alignment_recovers_the_camera_imu_rotation_and_the_bias(gravity):
    d = drive()
    a = align_camera_imu(d.R_wc, d.stamp_ns, d.imu, WINDOW, 1.0, gravity)
    tol_rot, tol_bias = alignment_bound(d, a)
    assert angle(a.R_ci, d.R_ci) < tol_rot
    assert np.linalg.norm(a.bias - d.bias) < tol_bias
    # the main axis is the turn's: its RMS rate is the arc's pi / 10 s over a fifth of the drive, roughly
    assert np.degrees(a.excitation_rad_s[0]) > 3.0


def test_alignment_under_a_wrong_mounting_fails():
    """The same samples aligned against a camera turned 10 deg: the estimate follows the camera, not the truth."""
    d = drive()
    turn = Rotation.from_rotvec([0.0, np.radians(10), 0.0]).as_matrix()
    a = align_camera_imu(d.R_wc @ turn.T, d.stamp_ns, d.imu, WINDOW, 1.0, False)
    assert angle(a.R_ci, turn @ d.R_ci) < alignment_bound(d, a)[0] < angle(a.R_ci, d.R_ci)


def _arc_errors(d, with_gyro: bool, seed: int = 3) -> np.ndarray:
    """Rotation error [rad] of the arc's frames after a solve of: tight pose priors at the true poses off the
    arc (the frames that see landmarks), between factors on fused relative rotations with a random walk of
    0.3 deg per frame and axis (the stage's default sigma), and the gyro factors when asked."""
    rng = np.random.default_rng(seed)
    n = len(d.stamp_ns)
    g = gtsam.NonlinearFactorGraph()
    tight = gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, 1e-4), np.full(3, 0.01)])
    for i in np.flatnonzero(~d.on_arc).tolist():
        g.add(gtsam.PriorFactorPose3(pose_key(i), gtsam.Pose3(gtsam.Rot3(d.R_wc[i]), d.C[i]), tight))
    sigma_f = np.radians(0.3)
    rel = np.einsum("nji,njk->nik", d.R_wc[:-1], d.R_wc[1:]) @ Rotation.from_rotvec(
        rng.normal(0, sigma_f, (n - 1, 3))).as_matrix()
    trel = np.einsum("nji,nj->ni", d.R_wc[:-1], d.C[1:] - d.C[:-1])
    between = gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, sigma_f), np.full(3, 0.03)])
    v = gtsam.Values()
    pose = gtsam.Pose3(gtsam.Rot3(d.R_wc[0]), d.C[0])
    v.insert(pose_key(0), pose)
    for i in range(n - 1):
        m = gtsam.Pose3(gtsam.Rot3(rel[i]), trel[i])
        g.add(gtsam.BetweenFactorPose3(pose_key(i), pose_key(i + 1), m, between))
        pose = pose.compose(m)
        v.insert(pose_key(i + 1), pose)
    if with_gyro:
        cfg = ImuConfig(gyro_noise_rad_s=d.noise_rad_s, gyro_bias_sigma_rad_s=0.0)
        for f in gyro_factors(d.R_wc, d.C, d.stamp_ns, d.imu, d.R_ci, d.bias, cfg, pose_key)[0]:
            g.add(f)
    out = gtsam.LevenbergMarquardtOptimizer(g, v).optimize()
    R = np.stack([out.atPose3(pose_key(i)).rotation().matrix() for i in range(n)])
    return angle(R[d.on_arc], d.R_wc[d.on_arc])


def test_gyro_factors_bound_the_rotation_over_an_arc_without_observations():
    """Held at both ends, the arc's rotations are a bridge of n = arc frames + 1 gyro factors of sigma s per
    axis: P(sup over the arc > a) <= 2 exp(-2 a^2 / (n s^2)) per axis, 3e-8 at a = 3 s sqrt(n); the norm over
    three axes is at most sqrt(3) times the largest. The fused chain alone (0.3 deg per frame and axis) is a
    bridge of sd 0.3 deg sqrt(n) / 2 at the arc's middle: its largest error stays under five times the gyro
    bound with probability ~1e-5 (Kolmogorov's distribution at 0.28)."""
    d = drive()
    n = int(d.on_arc.sum()) + 1
    s = gyro_sigma(np.array([0.1]), d.period_s, ImuConfig(gyro_noise_rad_s=d.noise_rad_s, gyro_bias_sigma_rad_s=0))
    bound = np.sqrt(3) * 3 * float(s[0]) * np.sqrt(n)
    with_gyro, without = _arc_errors(d, True), _arc_errors(d, False)
    assert with_gyro.max() < bound
    assert without.max() > 5 * bound


def test_gyro_sigma_adds_noise_and_bias_over_the_interval():
    cfg = ImuConfig(gyro_noise_rad_s=0.0025, gyro_bias_sigma_rad_s=0.0015)
    # 20 samples of 5 ms over 0.1 s: noise 0.0025 * 0.005 * sqrt(20), bias 0.0015 * 0.1
    expected = np.hypot(0.0025 * 0.005 * np.sqrt(20), 0.0015 * 0.1)
    assert gyro_sigma(np.array([0.1]), 0.005, cfg)[0] == pytest.approx(expected)


def test_no_gyro_factor_spans_an_imu_gap():
    d = drive(duration_s=10.0, arc=(4.0, 6.0))
    keep = (d.imu.stamp_ns <= 3.0e9) | (d.imu.stamp_ns >= 3.2e9)  # a 0.2 s gap from frame 30 to frame 32
    d2 = type(d.imu)(d.imu.stamp_ns[keep], d.imu.quat[keep], d.imu.gyro[keep])
    _, arrival, _ = gyro_factors(d.R_wc, d.C, d.stamp_ns, d2, d.R_ci, d.bias, ImuConfig(), pose_key)
    missing = sorted(set(range(1, len(d.stamp_ns))) - set(arrival.tolist()))
    assert missing == [31, 32]  # the factors arriving at frames 31 and 32


def test_attitude_factor_corrects_roll_and_pitch_and_leaves_heading():
    """One pose started 2 deg off in tilt and 2 deg in heading under a 10 deg prior there, with the AHRS's exact
    up direction at 0.3 deg: the tilt error shrinks by the variance ratio 0.3^2 / (0.3^2 + 10^2) ~ 1e-3
    (asserted below 1e-2 of it), the heading keeps the prior's (within 10 %: the two errors mix in second order)."""
    d = drive(duration_s=1.0, arc=(0.3, 0.6))
    i = 0
    tilt, heading = Rotation.from_rotvec([np.radians(2), 0, 0]), Rotation.from_rotvec([0, 0, np.radians(2)])
    R0 = (heading * tilt).as_matrix() @ d.R_wc[i]
    g = gtsam.NonlinearFactorGraph()
    cfg = ImuConfig(attitude_correlation_s=0.0)
    f, rows = attitude_factors(d.stamp_ns[:1], d.imu, d.R_ci, cfg, pose_key)
    assert rows.tolist() == [0]
    g.add(f[0])
    g.add(gtsam.PriorFactorPose3(pose_key(i), gtsam.Pose3(gtsam.Rot3(R0), d.C[i]), gtsam.noiseModel.Diagonal.Sigmas(
        np.r_[np.full(3, np.radians(10)), np.full(3, 0.01)])))
    v = gtsam.Values()
    v.insert(pose_key(i), gtsam.Pose3(gtsam.Rot3(R0), d.C[i]))
    R = gtsam.LevenbergMarquardtOptimizer(g, v).optimize().atPose3(pose_key(i)).rotation().matrix()
    err = Rotation.from_matrix(R @ d.R_wc[i].T).as_rotvec()  # world frame: x, y tilt; z heading
    assert np.linalg.norm(err[:2]) < 1e-2 * np.radians(2)
    assert err[2] == pytest.approx(np.radians(2), rel=0.1)


def test_without_samples_or_disabled_there_are_no_imu_factors():
    d = drive(duration_s=10.0, arc=(4.0, 6.0))
    empty = imu_table(d).slice(0, 0)
    assert imu_factors(None, d.R_wc, d.C, d.stamp_ns, ImuConfig()) is None
    assert imu_factors(empty, d.R_wc, d.C, d.stamp_ns, ImuConfig()) is None
    assert imu_factors(imu_table(d), d.R_wc, d.C, d.stamp_ns, ImuConfig(enabled=False)) is None
    given = imu_factors(imu_table(d), d.R_wc, d.C, d.stamp_ns, ImuConfig(camera_imu_rotation=d.R_ci.tolist()))
    assert len(given.groups["imu_gyro"][0]) == len(d.stamp_ns) - 1
    assert len(given.groups["imu_attitude"][0]) == len(d.stamp_ns)


def test_too_little_turning_gives_no_imu_factors():
    """A straight drive (no arc) turns the camera by the bounce alone, ~0.04 rad/s RMS: under a 5 deg/s
    threshold the stage refines without the IMU rather than trust an alignment about a barely seen axis."""
    d = drive(duration_s=10.0, arc=(20.0, 21.0))
    assert imu_factors(imu_table(d), d.R_wc, d.C, d.stamp_ns, ImuConfig(min_excitation_deg_s=5.0)) is None


def test_refine_without_an_imu_is_the_refinement_of_today():
    w = perturbed_world(n_frames=40, n_apples=20)
    args = (w.frame_poses, w.camera, w.landmarks_init, w.observations, None)
    empty = pa.table({c: pa.array([], pa.int64() if c == "stamp_ns" else pa.float64()) for c in (
        "stamp_ns", "qx", "qy", "qz", "qw", "wx_rad_s", "wy_rad_s", "wz_rad_s", "ax_m_s2", "ay_m_s2", "az_m_s2")})
    base = refine(*args, config=RefineConfig())["poses_refined"]
    assert refine(*args, config=RefineConfig(), imu=empty)["poses_refined"].equals(base)


def test_an_imu_without_orientation_gives_gyro_factors_only():
    """sensor_msgs/Imu without an orientation estimate sends zero quaternions: the alignment uses the rates
    alone (within the rate-only bound) and no attitude factor is made."""
    d = drive()
    table = imu_table(d)
    for c in ("qx", "qy", "qz", "qw"):
        table = table.set_column(table.schema.get_field_index(c), c, pa.array(np.zeros(table.num_rows)))
    stream = type(d.imu).from_table(table)
    a = align_camera_imu(d.R_wc, d.stamp_ns, stream, WINDOW, 1.0, True)
    assert angle(a.R_ci, d.R_ci) < alignment_bound(d, a)[0] and np.isnan(a.gravity_residual_deg)
    out = imu_factors(table, d.R_wc, d.C, d.stamp_ns, ImuConfig(align_window_s=0.5))
    assert len(out.groups["imu_gyro"][0]) == len(d.stamp_ns) - 1 and not out.groups["imu_attitude"][0]


def world_imu(R_wc: np.ndarray, stamp_ns: np.ndarray, R_ci: np.ndarray, rate_hz: float = 200.0) -> pa.Table:
    """Noise-free IMU samples of a camera that turns at a constant rate between frames (R_wc at stamp_ns):
    rates in IMU axes, orientation R_wc R_ci."""
    s = np.arange(stamp_ns[0], stamp_ns[-1] + 2e9 / rate_hz, int(1e9 / rate_hz), dtype=np.int64)  # past the last
    w_cam = Rotation.from_matrix(np.einsum("nji,njk->nik", R_wc[:-1], R_wc[1:])).as_rotvec() / (
        np.diff(stamp_ns)[:, None] / 1e9)
    k = np.clip(np.searchsorted(stamp_ns, s, side="right") - 1, 0, len(stamp_ns) - 2)
    held = (s - stamp_ns[k]) / 1e9
    R = Rotation.from_matrix(R_wc[k]) * Rotation.from_rotvec(w_cam[k] * held[:, None])
    quat = (R * Rotation.from_matrix(R_ci)).as_quat()
    gyro = w_cam[k] @ R_ci
    cols = {"stamp_ns": pa.array(s, pa.int64())}
    cols |= {c: quat[:, i] for i, c in enumerate(("qx", "qy", "qz", "qw"))}
    cols |= {c: gyro[:, i] for i, c in enumerate(("wx_rad_s", "wy_rad_s", "wz_rad_s"))}
    cols |= {c: np.zeros(len(s)) for c in ("ax_m_s2", "ay_m_s2", "az_m_s2")}
    return pa.table(cols)


def test_refine_with_an_imu_brings_its_factors_and_lowers_the_rotation_error():
    """The perturbed row world (fused rotation error 1 deg drift + 0.35 deg jitter) with an exact IMU whose
    mounting is given, on the twins' refine settings: one gyro factor per frame interval and one attitude
    factor per frame join the graph, and the refined rotations come closer to the truth than without them
    (the gyro takes out the jitter the landmarks leave, the attitude the tilt). The world is 2.6 s long: too
    short to align the IMU from the data as well as the calibration twin's two minutes do."""
    w = perturbed_world(n_frames=80, n_apples=40)
    stamp = w.frame_poses.column("stamp_ns").to_numpy()
    R_ci = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    args = (w.frame_poses, w.camera, w.landmarks_init, w.observations, None)
    twin = {"landmark_prior_sigma_m": 1.0, "between_translation_sigma_m": 0.03}
    out = refine(*args, config=RefineConfig(**twin, imu=ImuConfig(camera_imu_rotation=R_ci.tolist())),
                 imu=world_imu(w.R, stamp, R_ci))
    base = refine(*args, config=RefineConfig(**twin))
    assert out["refine_report"]["problem"]["factors"]["imu_gyro"] == len(stamp) - 1
    assert out["refine_report"]["problem"]["factors"]["imu_attitude"] == len(stamp)
    assert "imu_gyro" not in base["refine_report"]["problem"]["factors"]

    def rms(t):
        q = np.stack([t.column(c).to_numpy() for c in ("qx", "qy", "qz", "qw")], 1)
        return float(np.sqrt(np.mean(angle(Rotation.from_quat(q).as_matrix(), w.R) ** 2)))

    assert rms(out["poses_refined"]) < rms(base["poses_refined"])
