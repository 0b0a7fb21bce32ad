"""Recorded pose streams from the true camera poses: GNSS-VIO fusion output and raw VIO.

Fused (world = ENU): ``p_f = p + k(t) * drift_p(t) + jitter_p(t)`` and
``R_f = Exp(k(t) * drift_r(t) + jitter_r(t)) @ R``, where the drift is slow
(tens of cm, a few degrees), the jitter faster, and ``k = 1 + gain * a(t)``
grows with the turn activity ``a`` (yaw rate relative to a full turn rate,
low-pass filtered so errors linger after a turn).

Raw VIO (its own gravity-aligned odom frame at the first camera position,
x along the vehicle's initial heading): the true increments rotated by a
heading error that drifts and random-walks, scaled by a distance error, plus
a position random walk and small tilt errors; no GNSS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from sim.params import FusedPoseParams, VioParams
from sim.rng import stream
from sim.smooth import smooth_signal
from sim.trajectory import Trajectory
from sim.transforms import invert_T, make_T, rot_z, rotvec_to_matrix

GRID_S = 0.1
"""time step of the turn-activity filter and the VIO random walks [s]"""


@dataclass(frozen=True)
class PoseStream:
    """Poses ``T (N, 4, 4)`` at ``stamp_ns (N,)`` in the stream's world frame."""

    stamp_ns: np.ndarray
    T: np.ndarray


def turn_activity(traj: Trajectory, t: np.ndarray, p: FusedPoseParams) -> np.ndarray:
    """Low-pass filtered ``min(1, |yaw rate| / turn_rate)`` at times ``t`` [-]."""
    grid = np.arange(0.0, traj.duration_s + GRID_S, GRID_S)
    a = np.minimum(1.0, np.abs(np.degrees(traj.yaw_rate(grid))) / p.turn_rate_deg_s)
    alpha = GRID_S / max(p.turn_memory_s, GRID_S)
    filt = lfilter([alpha], [1.0, alpha - 1.0], a)
    return np.interp(t, grid, np.maximum(a, filt))


def fused_poses(traj: Trajectory, T_true: np.ndarray, stamps: np.ndarray, start_ns: int, p: FusedPoseParams,
                seed: int) -> PoseStream:
    """Corrupt true camera poses ``T_true (N, 4, 4)`` at ``stamps`` into fusion output."""
    t = (stamps - start_ns) / 1e9
    rng = stream(seed, "fused")
    drift = smooth_signal(rng, list(p.drift_m) + list(np.radians(p.drift_deg)), p.drift_period_s, terms=12)(t)
    jit = smooth_signal(rng, [p.jitter_m] * 3 + [np.radians(p.jitter_deg)] * 3, p.jitter_period_s, terms=12)(t)
    k = 1.0 + p.turn_gain * turn_activity(traj, t, p)
    e = k[:, None] * drift + jit
    R = rotvec_to_matrix(e[:, 3:]) @ T_true[:, :3, :3]
    return PoseStream(stamps, make_T(R, T_true[:, :3, 3] + e[:, :3]))


def vio_poses(traj: Trajectory, T_true: np.ndarray, stamps: np.ndarray, start_ns: int, p: VioParams,
              seed: int) -> tuple[PoseStream, np.ndarray]:
    """Raw VIO in its odom frame, and ``T_enu_odom`` (4, 4)."""
    t = (stamps - start_ns) / 1e9
    rng = stream(seed, "vio")
    grid = np.arange(0.0, traj.duration_s + 2 * GRID_S, GRID_S)
    walk = np.cumsum(rng.normal(0, np.radians(p.yaw_walk_deg) * np.sqrt(GRID_S), len(grid)))
    yaw_err = np.radians(p.yaw_drift_deg_min) / 60.0 * t + np.interp(t, grid, walk)
    pos_walk = np.cumsum(rng.normal(0, p.position_walk_m * np.sqrt(GRID_S), (len(grid), 3)), axis=0)
    scale = 1.0 + rng.normal(0, p.scale_error)
    tilt = smooth_signal(rng, [np.radians(p.tilt_error_deg)] * 2, (20.0, 120.0))(t)
    P = T_true[:, :3, 3]
    inc = np.diff(P, axis=0, prepend=P[:1])
    Rz = rot_z(yaw_err)
    pw = P[0] + np.cumsum(np.einsum("nij,nj->ni", Rz, inc) * scale, axis=0)
    pw += np.stack([np.interp(t, grid, pos_walk[:, i]) for i in range(3)], 1)
    tilt_v = np.concatenate([tilt, np.zeros((len(t), 1))], 1)
    Rw = Rz @ rotvec_to_matrix(tilt_v) @ T_true[:, :3, :3]
    T0 = traj.vehicle([0.0])[0]
    heading = np.arctan2(T0[1, 0], T0[0, 0])
    T_enu_odom = make_T(rot_z(heading), P[0])
    T_odom = invert_T(T_enu_odom)[None] @ make_T(Rw, pw)
    return PoseStream(stamps, T_odom), T_enu_odom
