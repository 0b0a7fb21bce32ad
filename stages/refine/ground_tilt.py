"""The camera's tilt bias from the LiDAR's ground: the level reference the camera-IMU alignment lacks.

With the camera-IMU rotation estimated from the data (:mod:`stages.refine.imu_align`), the camera's tilt is not
observed: a constant rotation ``R_b`` of every camera in its own axes, with ``R_ci`` turned back by it
(``R_wc R_b``, ``R_b^T R_ci``), leaves every gyro and attitude factor's residual unchanged, and along a straight
pass it is nearly free for the landmarks too (a rotation about the camera's path). The alignment then takes the
tilt of the first solve's poses (on the calibration twin: 0.36 deg about the driving direction; the camera-IMU
rotation ends 0.42 deg off the true one). The LiDAR, rigid with the camera through ``T_camera_lidar`` (the
bag's /tf_static), sees the ground:

- per scan, through a pose, the ground returns beside the vehicle (a band across the driving direction, the
  lowest returns of each side) give a plane: its rise to the left and its rise ahead [rad];
- a tilt of the poses about the driving direction adds to the rise to the left, and one about the left axis
  subtracts from the rise ahead, alike whichever way the vehicle drives; the terrain's own slopes change sign
  with the driving direction. On straight passes driven both ways (a serpentine over rows) the mean of the two
  directions' medians is the poses' tilt, and their half difference the terrain's slope.

Assumes the terrain's slope is the same for the passes of both directions (a block's corridors side by side),
and a LiDAR that sees the ground beside the vehicle. Not in the papers.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from schemas.table import TableRef
from stages.common.poses import Poses
from stages.refine.config import GroundTiltConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GroundTilt:
    """The poses' tilt: ``roll_rad`` about the driving direction and ``pitch_rad`` about the left axis
    (right-hand rule), ``forward_c``/``left_c (3,)`` those axes in camera coordinates (the frames' mean), and
    the evidence: straight scans fitted per direction ``scans (2,)``, the terrain's slopes across and along
    ``terrain_rad (2,)``, and the per-scan spread of the rise to the left (MAD-sd) ``spread_rad``."""

    roll_rad: float
    pitch_rad: float
    forward_c: np.ndarray
    left_c: np.ndarray
    scans: tuple[int, int]
    terrain_rad: tuple[float, float]
    spread_rad: float

    def rotation(self) -> np.ndarray:
        """``R_b (3, 3)``: the poses' tilt as a rotation in camera axes (``R_wc_estimated = R_wc R_b``)."""
        v = self.roll_rad * self.forward_c + self.pitch_rad * self.left_c
        return Rotation.from_rotvec(v).as_matrix()

    def summary(self) -> str:
        return (f"roll {np.degrees(self.roll_rad):+.3f} deg, pitch {np.degrees(self.pitch_rad):+.3f} deg over "
                f"{self.scans[0]} + {self.scans[1]} straight scans (per-scan spread {np.degrees(self.spread_rad):.2f} "
                f"deg; terrain slope across {np.degrees(self.terrain_rad[0]):+.2f}, along "
                f"{np.degrees(self.terrain_rad[1]):+.2f} deg)")


@dataclass(frozen=True)
class ScanSlopes:
    """Per fitted scan: rise to the left and rise ahead ``(S,)`` [rad], the driving direction ``forward (S, 3)``
    [ENU unit] and the camera rotation ``R_wc (S, 3, 3)`` at the scan."""

    left: np.ndarray
    ahead: np.ndarray
    forward: np.ndarray
    R_wc: np.ndarray


def scan_slopes(lidar: TableRef, poses: Poses, T_cl: np.ndarray, config: GroundTiltConfig) -> ScanSlopes:
    """The ground plane of each straight-driving scan through ``poses``, read one row group at a time."""
    out: list[tuple[np.ndarray, ...]] = []
    for g in range(0, lidar.num_row_groups, config.row_group_stride):
        t = lidar.read(row_groups=[g], columns=["scan_id", "stamp_ns", "x_m", "y_m", "z_m"])
        if t.num_rows:
            out.append(_row_group_slopes(t, poses, T_cl, config))
    if not out:
        z = np.zeros(0)
        return ScanSlopes(z, z, np.zeros((0, 3)), np.zeros((0, 3, 3)))
    return ScanSlopes(*(np.concatenate(c) for c in zip(*out, strict=True)))


def _row_group_slopes(t, poses: Poses, T_cl: np.ndarray, config: GroundTiltConfig) -> tuple[np.ndarray, ...]:
    """:class:`ScanSlopes` columns of the scans in one LIDAR table slice (whole scans)."""
    scan = t.column("scan_id").to_numpy().astype(np.int64)
    stamp = t.column("stamp_ns").to_numpy().astype(np.int64)
    p_l = np.stack([t.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1).astype(np.float64)
    sid, first, inv = np.unique(scan, return_index=True, return_inverse=True)
    dt = int(config.heading_baseline_s * 1e9)
    stamps = stamp[first]
    at, ok = poses.interpolate(stamps, config.max_pose_gap_ns)
    ahead_at, ok_a = poses.interpolate(stamps + dt, config.max_pose_gap_ns)
    behind_at, ok_b = poses.interpolate(stamps - dt, config.max_pose_gap_ns)
    valid = ok & ok_a & ok_b
    R = np.full((len(sid), 3, 3), np.nan)
    fwd = np.full((len(sid), 3), np.nan)
    R[ok] = at.R_wc
    a_full = np.full((len(sid), 3), np.nan)
    b_full = np.full((len(sid), 3), np.nan)
    a_full[ok_a], b_full[ok_b] = ahead_at.centre, behind_at.centre
    step = a_full - b_full
    speed = np.linalg.norm(step[:, :2], axis=1) / (2 * config.heading_baseline_s)
    valid &= speed >= config.min_speed_m_s
    fwd[valid] = np.c_[step[valid, :2] / np.linalg.norm(step[valid, :2], axis=1)[:, None], np.zeros(valid.sum())]
    # the returns in ENU relative to the LiDAR's origin (the pose's translation cancels), then in the scan's
    # (forward, left, up) axes
    keep = valid[inv]
    k = inv[keep]
    R_wl = R @ T_cl[:3, :3]
    d = np.einsum("nij,nj->ni", R_wl[k], p_l[keep])
    f = fwd[k]
    left = np.stack([-f[:, 1], f[:, 0]], 1)
    along = np.einsum("ij,ij->i", d[:, :2], f[:, :2])
    across = np.einsum("ij,ij->i", d[:, :2], left)
    lo, hi = config.across_m
    band = (np.abs(along) <= config.along_m) & (np.abs(across) >= lo) & (np.abs(across) <= hi)
    ground, k, across, along, z = _lowest(k[band], across[band], along[band], d[band, 2], config)
    sl, sa, n = _plane_slopes(k[ground], across[ground], along[ground], z[ground], len(sid))
    fit = valid & (n >= config.min_points)
    return sl[fit], sa[fit], fwd[fit], R[fit]


def _lowest(k, across, along, z, config: GroundTiltConfig):
    """The ground returns of each scan side: within ``ground_band_m`` above that side's low percentile."""
    side = (across > 0).astype(np.int64)
    key = k * 2 + side
    order = np.lexsort((z, key))
    key, k, across, along, z = key[order], k[order], across[order], along[order], z[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if len(key) else np.zeros(0, np.int64)
    counts = np.diff(np.r_[starts, len(key)])
    low = z[starts + np.floor(counts * config.low_percentile / 100.0).astype(np.int64)] if len(key) else z
    thr = np.repeat(low + config.ground_band_m, counts)
    enough = np.repeat(counts >= config.min_points // 2, counts)
    return (z <= thr) & enough, k, across, along, z


def _plane_slopes(k, a, b, z, n_scans: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares ``z = c + s_a a + s_b b`` per scan ``k``: slopes ``s_a``, ``s_b`` [rad] and point counts."""
    s = lambda w: np.bincount(k, weights=w, minlength=n_scans)
    one = np.ones(len(k))
    n, Sa, Sb, Sz = s(one), s(a), s(b), s(z)
    M = np.stack([np.stack([n, Sa, Sb], -1), np.stack([Sa, s(a * a), s(a * b)], -1),
                  np.stack([Sb, s(a * b), s(b * b)], -1)], 1)
    rhs = np.stack([Sz, s(a * z), s(b * z)], -1)
    ok = np.abs(np.linalg.det(M)) > 1e-9 if n_scans else np.zeros(0, bool)
    sol = np.full((n_scans, 3), np.nan)
    if ok.any():
        sol[ok] = np.linalg.solve(M[ok], rhs[ok][..., None])[..., 0]
    return np.arctan(sol[:, 1]), np.arctan(sol[:, 2]), np.where(ok, n, 0).astype(np.int64)


def ground_tilt(slopes: ScanSlopes, config: GroundTiltConfig) -> GroundTilt | None:
    """The poses' tilt from the scans' ground slopes (module docstring), or None (logged) when the scans do not
    cover straight passes in both directions."""
    if len(slopes.left) == 0:
        log.info("refine: ground tilt: no scan with a ground fit; the camera-IMU tilt stays the alignment's")
        return None
    # the passes' axis: the mean of the driving directions' doubled angles (one way and the other alike)
    f = slopes.forward[:, :2]
    doubled = np.arctan2(np.mean(2 * f[:, 0] * f[:, 1]), np.mean(f[:, 0] ** 2 - f[:, 1] ** 2))
    axis = np.array([np.cos(doubled / 2), np.sin(doubled / 2)])
    cos = f @ axis
    straight = np.abs(cos) >= np.cos(np.radians(config.max_heading_deg))
    dirs = [straight & (cos > 0), straight & (cos < 0)]
    counts = tuple(int(m.sum()) for m in dirs)
    if min(counts) < config.min_scans:
        log.info("refine: ground tilt: %d and %d straight scans the two ways (need %d each); the camera-IMU tilt "
                 "stays the alignment's", counts[0], counts[1], config.min_scans)
        return None
    left = [float(np.median(slopes.left[m])) for m in dirs]
    ahead = [float(np.median(slopes.ahead[m])) for m in dirs]
    use = dirs[0] | dirs[1]
    fwd_c = np.einsum("nji,nj->ni", slopes.R_wc[use], slopes.forward[use])
    left_w = np.stack([-slopes.forward[use, 1], slopes.forward[use, 0], np.zeros(use.sum())], 1)
    left_c = np.einsum("nji,nj->ni", slopes.R_wc[use], left_w)
    unit = lambda v: v / np.linalg.norm(v)
    res = slopes.left[use] - np.where(dirs[0][use], left[0], left[1])
    roll, pitch = (left[0] + left[1]) / 2, -(ahead[0] + ahead[1]) / 2
    if np.degrees(np.hypot(roll, pitch)) > config.max_correction_deg:
        log.warning("refine: ground tilt: the ground says the poses are tilted by %.2f deg (roll %.2f, pitch %.2f), "
                    "more than refine.imu.ground_tilt.max_correction_deg %.2f: not trusted (is the ground in the "
                    "band, is /tf_static's LiDAR extrinsic right?); the camera-IMU tilt stays the alignment's",
                    np.degrees(np.hypot(roll, pitch)), np.degrees(roll), np.degrees(pitch), config.max_correction_deg)
        return None
    return GroundTilt(roll_rad=roll, pitch_rad=pitch,
                      forward_c=unit(fwd_c.mean(0)), left_c=unit(left_c.mean(0)), scans=counts,
                      terrain_rad=((left[0] - left[1]) / 2, (ahead[0] - ahead[1]) / 2),
                      spread_rad=float(1.4826 * np.median(np.abs(res))))
