"""The camera-IMU rotation and the gyro bias, estimated from the data as a field user would (no IMU frame on
/tf_static): the gyro's rotation over windows of frames aligned with the camera poses' (Wahba's problem).

The rotation ``R_ci`` maps IMU axes into the camera's optical axes, so a rotation ``dR_imu`` the gyro
integrates over a window is ``dR_cam = R_ci dR_imu R_ci^T`` for the camera, and its rotation vector is
``R_ci`` times the gyro's. Per window of ``w`` frames the mean rates (rotation vector / duration) [rad/s]
obey ``r_gyro = R_ci^T r_cam + b`` (``b`` the gyro's constant bias), so both sets are centred, ``R_ci`` is
the Kabsch rotation between them and ``b`` the mean difference. A ground vehicle turns about the vertical,
which fixes the IMU's vertical in camera axes; its other axes see little rotation (bounce, vibration),
which fixes the rotation about the vertical, weakly. The tilt is then set from gravity: the least rotation
that takes the AHRS's mean up direction (the IMU's up, from its orientation output) onto the camera poses'
mean up, which leaves the rates' estimate about the vertical alone (a joint weighted Wahba fit let the
gravity vectors' residuals turn it by 4-5 deg on the calibration twin). Rates alone when the IMU reports no
orientation.

The poses are the refined ones of a first solve without IMU factors: the fused poses' rotation error grows
in the turns, which are the excitation, and tilts the turn axis by ~0.5 deg on the calibration twin.

Both steps take the tilt of those poses: a constant rotation of every camera in its own axes turns the
estimate back by as much (rates and up directions alike), and neither the gyro nor the AHRS can tell. The
LiDAR's ground then levels it (:mod:`stages.refine.ground_tilt`, in :func:`stages.refine.imu.imu_factors`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class ImuStream:
    """IMU samples ``(N,)`` in stamp order: ``stamp_ns``, orientation ``quat (N, 4)`` (x, y, z, w; IMU to ENU),
    angular rate ``gyro (N, 3)`` [rad/s, IMU axes]."""

    stamp_ns: np.ndarray
    quat: np.ndarray
    gyro: np.ndarray

    @classmethod
    def from_table(cls, table: pa.Table) -> ImuStream:
        """From a ``schemas.sensors.IMU`` table; rows with a non-finite rate are left out."""
        col = lambda c: table.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
        stamp = table.column("stamp_ns").to_numpy(zero_copy_only=False).astype(np.int64)
        gyro = np.stack([col(c) for c in ("wx_rad_s", "wy_rad_s", "wz_rad_s")], 1).reshape(-1, 3)
        quat = np.stack([col(c) for c in ("qx", "qy", "qz", "qw")], 1).reshape(-1, 4)
        order = np.argsort(stamp, kind="stable")
        ok = np.isfinite(gyro[order]).all(1)
        quat = quat[order][ok]
        norm = np.linalg.norm(quat, axis=1)
        # sensor_msgs/Imu without an orientation estimate sends a zero quaternion (covariance[0] = -1)
        quat[~(np.isfinite(norm) & (np.abs(norm - 1.0) < 0.1))] = np.nan
        return cls(stamp[order][ok], quat, gyro[order][ok])

    def up(self, stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ENU up direction in IMU axes by the orientation output at each stamp ``(F, 3)`` (the nearest
        sample), and whether it is known: the stamp within the samples' span and the sample's orientation set."""
        k = np.clip(np.searchsorted(self.stamp_ns, stamp_ns), 0, len(self.stamp_ns) - 1)
        prev = np.clip(k - 1, 0, None)
        k = np.where(np.abs(self.stamp_ns[prev] - stamp_ns) < np.abs(self.stamp_ns[k] - stamp_ns), prev, k)
        ok = np.isfinite(self.quat[k]).all(1) & (stamp_ns >= self.stamp_ns[0]) & (stamp_ns <= self.stamp_ns[-1])
        up = np.full((len(stamp_ns), 3), np.nan)
        if ok.any():
            up[ok] = Rotation.from_quat(self.quat[k[ok]]).as_matrix()[:, 2, :]  # R_enu_imu^T e_z
        return up, ok

    @property
    def period_s(self) -> float:
        """Median sample interval [s]."""
        return float(np.median(np.diff(self.stamp_ns))) / 1e9 if len(self.stamp_ns) > 1 else float("nan")


def gyro_orientation(imu: ImuStream, stamp_ns: np.ndarray, bias: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gyro's integrated orientation ``(F, 3, 3)`` (IMU axes at ``stamp_ns[k]`` in those at the first
    sample) with ``bias`` [rad/s] removed, the rate linear between samples (trapezoidal rule); and whether
    each stamp lies within the samples' span ``(F,)``. The running product is a prefix scan of ``log2(N)``
    vectorised passes."""
    n = len(imu.stamp_ns)
    inside = (stamp_ns >= imu.stamp_ns[0]) & (stamp_ns <= imu.stamp_ns[-1]) if n else np.zeros(len(stamp_ns), bool)
    if n < 2:
        return np.broadcast_to(np.eye(3), (len(stamp_ns), 3, 3)).copy(), inside
    rate = imu.gyro - bias
    dt = np.diff(imu.stamp_ns) / 1e9
    q = Rotation.from_rotvec(0.5 * (rate[:-1] + rate[1:]) * dt[:, None]).as_quat()
    d = 1
    while d < len(q):  # Hillis-Steele scan: q[i] <- q[i-d] * q[i]
        q[d:] = (Rotation.from_quat(q[:-d]) * Rotation.from_quat(q[d:])).as_quat()
        d *= 2
    at_sample = Rotation.concatenate([Rotation.identity(), Rotation.from_quat(q)])
    k = np.clip(np.searchsorted(imu.stamp_ns, stamp_ns, side="right") - 1, 0, n - 2)
    held = np.clip((stamp_ns - imu.stamp_ns[k]) / 1e9, 0.0, dt[k])
    w_end = rate[k] + (rate[k + 1] - rate[k]) * (held / dt[k])[:, None]
    R = (at_sample[k] * Rotation.from_rotvec(0.5 * (rate[k] + w_end) * held[:, None])).as_matrix()
    return R, inside


@dataclass(frozen=True)
class Alignment:
    """``R_ci (3, 3)`` IMU axes in camera axes, gyro ``bias (3,)`` [rad/s], over ``windows`` windows: the rate
    residual RMS per axis ``residual_rad_s`` and the centred camera rates' principal RMS ``excitation_rad_s
    (3,)`` (largest first: the turns, then what fixes the rotation about the turn axis), the gravity
    residual RMS ``gravity_residual_deg`` (NaN without an orientation output)."""

    R_ci: np.ndarray
    bias: np.ndarray
    windows: int
    residual_rad_s: float
    excitation_rad_s: np.ndarray
    gravity_residual_deg: float

    def summary(self) -> str:
        e = np.degrees(self.excitation_rad_s)
        return (f"{self.windows} windows, excitation {e[0]:.2f}/{e[1]:.2f}/{e[2]:.2f} deg/s, rate residual "
                f"{np.degrees(self.residual_rad_s):.3f} deg/s, gravity residual {self.gravity_residual_deg:.2f} deg, "
                f"bias {np.round(self.bias, 5).tolist()} rad/s")


def _kabsch(M: np.ndarray) -> np.ndarray:
    """The rotation ``R`` maximising ``trace(R^T M)`` (``M = sum a b^T`` for ``a ~ R b``)."""
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def _tilt(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least rotation taking direction ``a`` to direction ``b`` (about their common normal)."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    n = np.linalg.norm(axis)
    return Rotation.from_rotvec(axis / n * np.arctan2(n, a @ b)).as_matrix() if n > 0 else np.eye(3)


def window_rates(R_wc: np.ndarray, stamp_ns: np.ndarray, imu: ImuStream, window: int, max_gap_s: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean rates over each window of ``window`` frame rows, camera ``(K, 3)`` and raw gyro ``(K, 3)``
    [rad/s], and the rows ``(K,)`` starting them; windows longer than ``window`` times ``max_gap_s``, or
    outside the IMU's span, are left out."""
    G, inside = gyro_orientation(imu, stamp_ns, np.zeros(3))
    w = min(window, len(stamp_ns) - 1)
    if w < 1:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64)
    T = (stamp_ns[w:] - stamp_ns[:-w]) / 1e9
    ok = inside[w:] & inside[:-w] & (T > 0) & (T <= w * max_gap_s)
    rows = np.flatnonzero(ok)
    Ts = T[rows][:, None]
    cam = Rotation.from_matrix(np.einsum("nji,njk->nik", R_wc[rows], R_wc[rows + w])).as_rotvec() / Ts
    gyro = Rotation.from_matrix(np.einsum("nji,njk->nik", G[rows], G[rows + w])).as_rotvec() / Ts
    return cam, gyro, rows


def align_camera_imu(R_wc: np.ndarray, stamp_ns: np.ndarray, imu: ImuStream, window: int, max_gap_s: float,
                     gravity: bool) -> Alignment:
    """:class:`Alignment` of ``imu`` to the camera poses ``R_wc (F, 3, 3)`` (camera to ENU) at ``stamp_ns``
    over windows of ``window`` frames (frame gaps above ``max_gap_s`` [s] end a window); with ``gravity``
    the AHRS's up direction joins the fit. Needs at least 3 windows."""
    cam, gyro, rows = window_rates(R_wc, stamp_ns, imu, window, max_gap_s)
    if len(rows) < 3:
        raise ValueError(f"camera-IMU alignment: {len(rows)} windows of {window} frames within the IMU's span; "
                         "need at least 3")
    A, B = cam - cam.mean(0), gyro - gyro.mean(0)
    R = _kabsch(A.T @ B)
    up_imu, known = imu.up(stamp_ns)
    up_imu, up_cam = up_imu[known], R_wc[known, 2, :]  # ENU up in IMU and camera axes
    if gravity and known.any():
        R = _tilt(up_imu.mean(0) @ R.T, up_cam.mean(0)) @ R
    bias = gyro.mean(0) - R.T @ cam.mean(0)
    res = gyro - cam @ R - bias
    up_err = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", up_cam, up_imu @ R.T), -1.0, 1.0)))
    return Alignment(R, bias, len(rows), float(np.sqrt(np.mean(res ** 2))),
                     np.linalg.svd(A / np.sqrt(len(A)), compute_uv=False),
                     float(np.sqrt(np.mean(up_err ** 2))) if len(up_err) else float("nan"))


def bias_given_rotation(R_wc: np.ndarray, stamp_ns: np.ndarray, imu: ImuStream, R_ci: np.ndarray, window: int,
                        max_gap_s: float) -> np.ndarray:
    """The gyro bias [rad/s] under a known ``R_ci``: the mean of ``r_gyro - R_ci^T r_cam`` over the windows."""
    cam, gyro, _ = window_rates(R_wc, stamp_ns, imu, window, max_gap_s)
    return (gyro - cam @ R_ci).mean(0) if len(cam) else np.zeros(3)
