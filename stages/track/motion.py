"""The motion prior: image motion of static apples predicted from the fused camera poses and a depth.

Frames: poses are camera-to-ENU (``T_wc``) in the optical frame (x right, y down,
z forward); pixels are full-resolution image coordinates. A static point seen
at pixel ``uv_a`` with depth ``z_a`` (camera-a z, metres) in frame ``a`` lies at
``X = c_a + R_a z_a K^-1 [u, v, 1]``; its pixel in frame ``b`` is the projection
of ``X`` with ``T_wc(b)``. Each track's depth starts at the camera-to-row
distance and is replaced by its running triangulation (least-squares point
closest to all its viewing rays) once those rays span the minimum parallax.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas.types import Intrinsics, quat_to_matrix


@dataclass(frozen=True)
class CameraPose:
    """Camera-to-ENU pose: rotation ``R (3, 3)`` (optical axes in ENU columns) and centre ``c (3,)`` [m]."""

    R: np.ndarray
    c: np.ndarray


class PoseLookup:
    """Poses of the frames that have one (``frame_poses`` rows), looked up by ``frame_id``."""

    def __init__(self, frame_id: np.ndarray, R: np.ndarray, c: np.ndarray):
        order = np.argsort(frame_id, kind="stable")
        self.frame_id = np.asarray(frame_id, np.int64)[order]
        self.R = np.asarray(R, np.float64).reshape(-1, 3, 3)[order]
        self.c = np.asarray(c, np.float64).reshape(-1, 3)[order]

    @classmethod
    def from_table(cls, frame_poses: pa.Table) -> "PoseLookup":
        """From a ``frame_poses`` table (``frame_id``, ``x_m y_m z_m``, ``qx qy qz qw``); NaN poses are skipped."""
        if frame_poses.num_rows == 0:
            return cls(np.zeros(0, np.int64), np.zeros((0, 3, 3)), np.zeros((0, 3)))
        fid = frame_poses.column("frame_id").to_numpy()
        c = np.stack([frame_poses.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1)
        q = np.stack([frame_poses.column(k).to_numpy() for k in ("qx", "qy", "qz", "qw")], 1)
        ok = np.isfinite(c).all(1) & np.isfinite(q).all(1) & (np.linalg.norm(q, axis=1) > 0)
        return cls(fid[ok], quat_to_matrix(q[ok]) if ok.any() else np.zeros((0, 3, 3)), c[ok])

    def subset(self, start: int, stop: int) -> "PoseLookup":
        """The poses of frames ``start <= frame_id < stop``."""
        i0, i1 = np.searchsorted(self.frame_id, [start, stop])
        return PoseLookup(self.frame_id[i0:i1], self.R[i0:i1], self.c[i0:i1])

    def __len__(self) -> int:
        return len(self.frame_id)

    def get(self, frame_id: int) -> CameraPose | None:
        i = int(np.searchsorted(self.frame_id, frame_id))
        if i < len(self.frame_id) and self.frame_id[i] == frame_id:
            return CameraPose(self.R[i], self.c[i])
        return None


def pixel_rays(K: Intrinsics, uv: np.ndarray) -> np.ndarray:
    """Camera-frame rays ``(n, 3)`` with z = 1 through pixels ``uv (n, 2)``."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    return np.stack([(uv[:, 0] - K.cx) / K.fx, (uv[:, 1] - K.cy) / K.fy, np.ones(len(uv))], axis=1)


def backproject(K: Intrinsics, pose: CameraPose, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """World points ``(n, 3)`` [m, ENU] at camera depth ``depth (n,)`` [m] behind pixels ``uv (n, 2)``."""
    p_c = pixel_rays(K, uv) * np.asarray(depth, np.float64).reshape(-1, 1)
    return p_c @ pose.R.T + pose.c


def project(K: Intrinsics, pose: CameraPose, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(n, 2)`` and camera depths ``(n,)`` [m] of world points ``X (n, 3)``; NaN pixels behind the camera."""
    p_c = (np.asarray(X, np.float64).reshape(-1, 3) - pose.c) @ pose.R
    z = p_c[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K.fx * p_c[:, 0] / z + K.cx, K.fy * p_c[:, 1] / z + K.cy], axis=1)
    uv[z <= 0] = np.nan
    return uv, z


def depth_of(pose: CameraPose, X: np.ndarray) -> np.ndarray:
    """Camera z [m] of world points ``X (n, 3)`` in ``pose``."""
    return ((np.asarray(X, np.float64).reshape(-1, 3) - pose.c) @ pose.R)[:, 2]


def world_rays(K: Intrinsics, pose: CameraPose, uv: np.ndarray) -> np.ndarray:
    """Unit viewing directions ``(n, 3)`` in ENU through pixels ``uv (n, 2)``."""
    d = pixel_rays(K, uv) @ pose.R.T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


class RayTriangulator:
    """Running least-squares triangulation of many tracks, one row of accumulators per track.

    For rays ``(c_i, d_i)`` the point closest to all of them solves
    ``sum(I - d_i d_i^T) X = sum(I - d_i d_i^T) c_i``; the sums are kept per track so an
    observation costs O(1). ``first`` keeps each track's first ray, so the parallax (angle
    between the first and the latest ray) says when the solution is well conditioned.
    """

    def __init__(self) -> None:
        self.A = np.zeros((0, 3, 3))
        self.b = np.zeros((0, 3))
        self.first = np.full((0, 3), np.nan)
        self.cos_parallax = np.ones(0)

    def __len__(self) -> int:
        return len(self.b)

    def extend(self, n: int) -> None:
        """Append ``n`` tracks with no observation."""
        self.A = np.concatenate([self.A, np.zeros((n, 3, 3))])
        self.b = np.concatenate([self.b, np.zeros((n, 3))])
        self.first = np.concatenate([self.first, np.full((n, 3), np.nan)])
        self.cos_parallax = np.concatenate([self.cos_parallax, np.ones(n)])

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the tracks selected by ``mask`` (the others ended)."""
        self.A, self.b, self.first, self.cos_parallax = self.A[mask], self.b[mask], self.first[mask], \
            self.cos_parallax[mask]

    def observe(self, idx: np.ndarray, c: np.ndarray, d: np.ndarray) -> None:
        """Add the ray from camera centre ``c (3,)`` along unit directions ``d (k, 3)`` to tracks ``idx (k,)``."""
        if len(idx) == 0:
            return
        P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        self.A[idx] += P
        self.b[idx] += P @ c
        new = np.isnan(self.first[idx, 0])
        self.first[idx[new]] = d[new]
        self.cos_parallax[idx] = np.minimum(self.cos_parallax[idx], np.einsum("ij,ij->i", self.first[idx], d))

    def fold(self, keep: np.ndarray, gone: np.ndarray) -> None:
        """Add the rays of tracks ``gone`` to tracks ``keep`` (index arrays of equal length): the sums
        add up; the parallax becomes the widest of either track's own and the angle between their
        first rays (a lower bound of the union's, kept cheap)."""
        keep, gone = np.asarray(keep, np.int64), np.asarray(gone, np.int64)
        self.A[keep] += self.A[gone]
        self.b[keep] += self.b[gone]
        fk, fg = self.first[keep], self.first[gone]
        both = ~np.isnan(fk[:, 0]) & ~np.isnan(fg[:, 0])
        cross = np.where(both, np.einsum("ij,ij->i", np.nan_to_num(fk), np.nan_to_num(fg)), 1.0)
        self.cos_parallax[keep] = np.minimum.reduce([self.cos_parallax[keep], self.cos_parallax[gone], cross])
        self.first[keep] = np.where(np.isnan(fk[:, :1]), fg, fk)

    def points(self, min_parallax_deg: float) -> tuple[np.ndarray, np.ndarray]:
        """Triangulated points ``(n, 3)`` [m, ENU] and whether each is usable (parallax reached)."""
        ok = self.cos_parallax <= np.cos(np.radians(min_parallax_deg))
        ok &= ~np.isnan(self.first[:, 0])
        X = np.full((len(self.b), 3), np.nan)
        if ok.any():
            X[ok] = np.linalg.solve(self.A[ok], self.b[ok][:, :, None])[:, :, 0]
        return X, ok & np.isfinite(X).all(1)
