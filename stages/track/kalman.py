"""Constant-velocity Kalman filters over many boxes at once (the SORT and ByteTrack motion models).

Both filters keep ``x (n, 8|7)`` means and ``P (n, d, d)`` covariances for all
tracks and predict/update them with batched matrix products. Pixel units;
one step is one frame.
"""

from __future__ import annotations

import numpy as np


def _cv_transition(dim_pos: int, dim_vel: int) -> np.ndarray:
    F = np.eye(dim_pos + dim_vel)
    F[np.arange(dim_vel), dim_pos + np.arange(dim_vel)] = 1.0
    return F


class SortKalman:
    """SORT's filter: state ``(u, v, s, r, du, dv, ds)`` with ``s`` the box area and ``r`` its aspect w/h.

    Noise as published with SORT: measurement variance 1 (10 for s, r), initial variance 10
    (10^4 for the velocities), process variance 1 (0.01 for the velocities, 1e-4 for ds).
    """

    F = _cv_transition(4, 3)
    H = np.eye(4, 7)
    R = np.diag([1.0, 1.0, 10.0, 10.0])
    Q = np.diag([1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.0001])
    P0 = np.diag([10.0, 10.0, 10.0, 10.0, 1e4, 1e4, 1e4])

    def __init__(self) -> None:
        self.x = np.zeros((0, 7))
        self.P = np.zeros((0, 7, 7))

    @staticmethod
    def to_z(boxes: np.ndarray) -> np.ndarray:
        w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
        return np.stack([boxes[:, 0] + w / 2, boxes[:, 1] + h / 2, w * h, w / np.maximum(h, 1e-9)], axis=1)

    @staticmethod
    def to_box(x: np.ndarray) -> np.ndarray:
        s = np.maximum(x[:, 2], 0.0)
        w = np.sqrt(s * np.maximum(x[:, 3], 0.0))
        h = np.where(w > 0, s / np.where(w > 0, w, 1.0), 0.0)
        return np.stack([x[:, 0] - w / 2, x[:, 1] - h / 2, x[:, 0] + w / 2, x[:, 1] + h / 2], axis=1)

    def add(self, boxes: np.ndarray) -> None:
        x = np.zeros((len(boxes), 7))
        x[:, :4] = self.to_z(boxes)
        self.x = np.vstack([self.x, x])
        self.P = np.concatenate([self.P, np.repeat(self.P0[None], len(boxes), axis=0)])

    def keep(self, mask: np.ndarray) -> None:
        self.x, self.P = self.x[mask], self.P[mask]

    def predict(self) -> np.ndarray:
        """Advance one frame; returns the predicted boxes ``(n, 4)``."""
        # an area that would turn negative stops shrinking (as in SORT)
        shrink = self.x[:, 6] + self.x[:, 2] <= 0
        self.x[shrink, 6] = 0.0
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T + self.Q
        return self.to_box(self.x)

    def update(self, idx: np.ndarray, boxes: np.ndarray) -> None:
        if len(idx) == 0:
            return
        z = self.to_z(boxes)
        x, P = self.x[idx], self.P[idx]
        S = self.H @ P @ self.H.T + self.R
        Kg = P @ self.H.T @ np.linalg.inv(S)
        self.x[idx] = x + (Kg @ (z - x @ self.H.T)[:, :, None])[:, :, 0]
        self.P[idx] = (np.eye(7) - Kg @ self.H) @ P


class XyahKalman:
    """ByteTrack's filter: state ``(cx, cy, a, h, vcx, vcy, va, vh)``, ``a = w/h``; noise scales with box height.

    Standard deviations are 1/20 of the height for positions and 1/160 for velocities (the aspect
    ratio gets fixed 1e-2 / 1e-5 / 1e-1 values), as published with DeepSORT/ByteTrack.
    """

    F = _cv_transition(4, 4)
    H = np.eye(4, 8)
    w_pos = 1.0 / 20
    w_vel = 1.0 / 160

    def __init__(self) -> None:
        self.x = np.zeros((0, 8))
        self.P = np.zeros((0, 8, 8))

    @staticmethod
    def to_z(boxes: np.ndarray) -> np.ndarray:
        w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
        return np.stack([boxes[:, 0] + w / 2, boxes[:, 1] + h / 2, w / np.maximum(h, 1e-9), h], axis=1)

    @staticmethod
    def to_box(x: np.ndarray) -> np.ndarray:
        w = x[:, 2] * x[:, 3]
        return np.stack([x[:, 0] - w / 2, x[:, 1] - x[:, 3] / 2, x[:, 0] + w / 2, x[:, 1] + x[:, 3] / 2], axis=1)

    def initiate(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean ``(m, 8)`` and covariance ``(m, 8, 8)`` of new tracks at ``boxes``."""
        z = self.to_z(boxes)
        x = np.concatenate([z, np.zeros_like(z)], axis=1)
        h = z[:, 3]
        std = np.stack([2 * self.w_pos * h, 2 * self.w_pos * h, np.full_like(h, 1e-2), 2 * self.w_pos * h,
                        10 * self.w_vel * h, 10 * self.w_vel * h, np.full_like(h, 1e-5), 10 * self.w_vel * h], 1)
        P = np.einsum("ni,ij->nij", std ** 2, np.eye(8))
        return x, P

    def predict(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = x[:, 3]
        std = np.stack([self.w_pos * h, self.w_pos * h, np.full_like(h, 1e-2), self.w_pos * h,
                        self.w_vel * h, self.w_vel * h, np.full_like(h, 1e-5), self.w_vel * h], 1)
        Q = np.einsum("ni,ij->nij", std ** 2, np.eye(8))
        return x @ self.F.T, self.F @ P @ self.F.T + Q

    def update(self, x: np.ndarray, P: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = self.to_z(boxes)
        h = x[:, 3]
        std = np.stack([self.w_pos * h, self.w_pos * h, np.full_like(h, 1e-1), self.w_pos * h], 1)
        R = np.einsum("ni,ij->nij", std ** 2, np.eye(4))
        S = self.H @ P @ self.H.T + R
        Kg = P @ self.H.T @ np.linalg.inv(S)
        x = x + (Kg @ (z - x @ self.H.T)[:, :, None])[:, :, 0]
        P = (np.eye(8) - Kg @ self.H) @ P
        return x, P
