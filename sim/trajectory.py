"""The traversal: one serpentine drive down every corridor beside a fruit row, and the rig's poses along it.

Vehicle frame: x forward, y left, z up, origin on the ground. The camera is
mounted looking left, so the vehicle drives +u in the corridor below a fruit
row and -u in the corridor above it, turning at the headlands in between
(semicircular U-turns, slowed down). The path is smoothed so heading and
speed are continuous; poses are smooth functions of time (cubic splines plus
sums of sinusoids for vibration), so the IMU can differentiate them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from sim.layout import OrchardFrame, RowLayout
from sim.params import RecordingParams, RigParams, TraversalParams
from sim.rng import stream
from sim.smooth import SmoothSignal, smooth_signal
from sim.terrain import Terrain
from sim.transforms import make_T, rot_x, rotvec_to_matrix, rpy_to_matrix

DS = 0.02
"""path sampling step [m]"""

R_VEHICLE_OPTICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""camera optical axes in the vehicle frame when looking left: x_opt = +x, y_opt = -z, z_opt = +y"""
R_OPTICAL_IMU = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
"""IMU axes (x along the optical axis, y left, z up: the camera body frame) in the optical frame"""


def corridor_plan(rows: RowLayout, trav: TraversalParams, rig: RigParams,
                  rec: RecordingParams | None = None) -> list[tuple[float, int, int]]:
    """Corridors in driving order: ``(v of the vehicle line, direction +1/-1 along u, scanned row index)``.

    ``rec.start_at_far_end`` reverses the order, ``rec.reverse_rows`` every direction; either keeps the drive a
    serpentine (consecutive corridors still alternate their direction).
    """
    rec = rec or RecordingParams()
    d = trav.camera_to_row_m + rig.camera_position_m[1]
    plan = []
    for r in np.flatnonzero(rows.fruit):
        plan.append((float(rows.v_m[r] - d), +1, int(r)))
        plan.append((float(rows.v_m[r] + d), -1, int(r)))
    if rec.start_at_far_end:
        plan = plan[::-1]
    if rec.reverse_rows:
        plan = [(v, -k, r) for v, k, r in plan]
    return plan


def _path(rows: RowLayout, trav: TraversalParams, rig: RigParams, rec: RecordingParams,
          seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Polyline ``(N, 2)`` in the orchard frame at ``DS`` spacing and the scanned row index per sample (-1: none)."""
    plan = corridor_plan(rows, trav, rig, rec)
    u_lo, u_hi = -trav.headland_m, rows.length_m + trav.headland_m
    pts: list[np.ndarray] = []
    lab: list[np.ndarray] = []

    def line(a: np.ndarray, b: np.ndarray, label: int) -> None:
        n = max(int(np.ceil(np.linalg.norm(b - a) / DS)), 1)
        f = np.arange(n)[:, None] / n
        pts.append(a + f * (b - a))
        lab.append(np.full(n, label))

    v0, d0, _ = plan[0]
    if d0 > 0:
        line(np.array([u_lo - trav.lead_in_m, v0]), np.array([u_lo, v0]), -1)
    else:
        line(np.array([u_hi + trav.lead_in_m, v0]), np.array([u_hi, v0]), -1)
    for k, (v, d, r) in enumerate(plan):
        a, b = (u_lo, u_hi) if d > 0 else (u_hi, u_lo)
        line(np.array([a, v]), np.array([b, v]), r)
        if k + 1 < len(plan):
            v1 = plan[k + 1][0]
            rho = (v1 - v) / 2
            n = max(int(np.ceil(np.pi * abs(rho) / DS)), 2)
            al = np.arange(n) / n * np.pi
            # the turn bulges beyond the row end b (rho < 0 when the next corridor lies at a smaller v)
            pts.append(np.stack([b + d * abs(rho) * np.sin(al), (v + v1) / 2 - rho * np.cos(al)], 1))
            lab.append(np.full(n, -1))
    v, d, _ = plan[-1]
    b = u_hi if d > 0 else u_lo
    line(np.array([b, v]), np.array([b + d * trav.lead_in_m, v]), -1)
    P = np.concatenate(pts)
    L = np.concatenate(lab)
    # driver's lateral wander, then smoothing so curvature has no jumps at line/arc junctions
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    tang = np.gradient(P, axis=0)
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-12)
    normal = np.stack([-tang[:, 1], tang[:, 0]], 1)
    wander = smooth_signal(stream(seed, "traverse.wander"), trav.lateral_wander_m, trav.wander_wavelength_m)(s)
    P = P + normal * wander
    P = gaussian_filter1d(P, 0.5 / DS, axis=0, mode="nearest")
    return P, L


@dataclass(frozen=True)
class Trajectory:
    """Poses of the vehicle and the rig's sensors as functions of time ``t`` [s] since the start."""

    duration_s: float
    frame: OrchardFrame
    terrain: Terrain
    s_of_t: CubicSpline
    """arc length travelled vs time [m]"""
    path: CubicSpline
    """orchard-frame ``(u, v)`` of the vehicle origin vs arc length [m]"""
    label_t: np.ndarray
    label: np.ndarray
    vibration: SmoothSignal
    bounce: SmoothSignal
    T_vc: np.ndarray
    """camera (optical) in the vehicle frame"""
    T_vl: np.ndarray
    """LiDAR in the vehicle frame"""
    T_ci: np.ndarray
    """IMU in the camera optical frame"""

    def scanned_row(self, t) -> np.ndarray:
        """Index of the row being scanned at ``t`` (-1 in turns and lead-in/out)."""
        i = np.clip(np.searchsorted(self.label_t, np.asarray(t, float)), 0, len(self.label) - 1)
        return self.label[i]

    def planar(self, t, order: int = 0) -> np.ndarray:
        """Orchard-frame ``(u, v)`` of the vehicle origin ``(N, 2)`` or its first/second time derivative."""
        t = np.atleast_1d(np.asarray(t, float))
        s = self.s_of_t(t)
        if order == 0:
            return self.path(s)
        sd = self.s_of_t(t, 1)[:, None]
        if order == 1:
            return self.path(s, 1) * sd
        return self.path(s, 2) * sd ** 2 + self.path(s, 1) * self.s_of_t(t, 2)[:, None]

    def yaw_rate(self, t) -> np.ndarray:
        """Heading rate of the path (without vibration) [rad/s]."""
        d1, d2 = self.planar(t, 1), self.planar(t, 2)
        return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum((d1 ** 2).sum(1), 1e-9)

    def vehicle(self, t) -> np.ndarray:
        """``T_world_vehicle (N, 4, 4)`` at times ``t`` (ENU)."""
        t = np.atleast_1d(np.asarray(t, float))
        uv, duv = self.planar(t), self.planar(t, 1)
        ex, ey = self.frame.to_enu(uv[:, 0], uv[:, 1])
        fx, fy = self.frame.to_enu(duv[:, 0], duv[:, 1])
        hx, hy = self.terrain.gradient(ex, ey)
        z = self.terrain.height(ex, ey) + self.bounce(t)[:, 0]
        f = np.stack([fx, fy, hx * fx + hy * fy], 1)
        f /= np.linalg.norm(f, axis=1, keepdims=True)
        n = np.stack([-hx, -hy, np.ones_like(hx)], 1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        left = np.cross(n, f)
        left /= np.linalg.norm(left, axis=1, keepdims=True)
        fwd = np.cross(left, n)
        R = np.stack([fwd, left, n], axis=2) @ rotvec_to_matrix(self.vibration(t))
        return make_T(R, np.stack([ex, ey, z], 1))

    def camera(self, t) -> np.ndarray:
        """``T_world_camera`` (optical frame) ``(N, 4, 4)``."""
        return self.vehicle(t) @ self.T_vc

    def lidar(self, t) -> np.ndarray:
        return self.vehicle(t) @ self.T_vl

    def imu(self, t) -> np.ndarray:
        return self.camera(t) @ self.T_ci


def build_trajectory(rows: RowLayout, frame: OrchardFrame, terrain: Terrain, trav: TraversalParams, rig: RigParams,
                     seed: int, rec: RecordingParams | None = None) -> Trajectory:
    """Plan the drive and its speed profile; fit the pose splines (``seed``: the recording seed)."""
    P, L = _path(rows, trav, rig, rec or RecordingParams(), seed)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    d1 = np.gradient(P, s, axis=0)
    d2 = np.gradient(d1, s, axis=0)
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    turning = gaussian_filter1d((kappa > 0.1).astype(float), 1.5 / DS, mode="nearest")
    speed = trav.speed_m_s + (trav.turn_speed_m_s - trav.speed_m_s) * np.minimum(1.0, 1.6 * turning)
    ramp_len = 3.0
    ramp = np.minimum(np.clip(s / ramp_len, 0, 1), np.clip((s[-1] - s) / ramp_len, 0, 1))
    speed *= 0.4 + 0.6 * (3 * ramp ** 2 - 2 * ramp ** 3)
    t = np.concatenate([[0.0], np.cumsum(2 * seg / (speed[1:] + speed[:-1]))])
    duration = float(t[-1])
    if trav.max_duration_s is not None:
        duration = min(duration, float(trav.max_duration_s))
    s_of_t = CubicSpline(t, s)
    path = CubicSpline(s, P)
    rng = stream(seed, "traverse.vibration")
    vib = smooth_signal(rng, np.radians(trav.vibration_deg), trav.vibration_period_s, terms=14)
    bounce = smooth_signal(rng, trav.bounce_m, trav.vibration_period_s, terms=10)
    R_vc = R_VEHICLE_OPTICAL @ rot_x(np.radians(rig.camera_pitch_deg))
    T_vc = make_T(R_vc, np.asarray(rig.camera_position_m, float))
    T_vl = make_T(rpy_to_matrix(rig.lidar_rpy_deg), np.asarray(rig.lidar_position_m, float))
    T_ci = make_T(R_OPTICAL_IMU, np.zeros(3))
    return Trajectory(duration_s=duration, frame=frame, terrain=terrain, s_of_t=s_of_t, path=path, label_t=t, label=L,
                      vibration=vib, bounce=bounce, T_vc=T_vc, T_vl=T_vl, T_ci=T_ci)
