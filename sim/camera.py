"""The pinhole camera model: intrinsics from resolution and field of view, pixel rays, projection."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim.params import CameraParams


@dataclass(frozen=True)
class CameraModel:
    """Rectified pinhole camera; pixel ``(col, row)`` has its centre at image coordinates ``(col, row)``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_params(cls, p: CameraParams) -> "CameraModel":
        """``fx = fy = W / 2 / tan(hfov / 2)``; principal point near the centre by the configured offset."""
        f = p.width_px / 2.0 / np.tan(np.radians(p.hfov_deg) / 2.0)
        return cls(p.width_px, p.height_px, float(f), float(f),
                   float((p.width_px - 1) / 2.0 + p.principal_offset[0] * p.width_px),
                   float((p.height_px - 1) / 2.0 + p.principal_offset[1] * p.height_px))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @cached_property
    def rays(self) -> np.ndarray:
        """Ray direction of every pixel in the camera frame, row-major ``(H * W, 3)`` float32, z = 1.

        With z = 1 a ray's hit distance is the point's depth along the optical axis.
        """
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        d = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], -1)
        return d.reshape(-1, 3).astype(np.float32)

    def project(self, Xc: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(N, 2)`` of camera-frame points ``(N, 3)`` (z > 0 assumed)."""
        Xc = np.asarray(Xc, float)
        return np.stack([self.fx * Xc[:, 0] / Xc[:, 2] + self.cx, self.fy * Xc[:, 1] / Xc[:, 2] + self.cy], 1)
