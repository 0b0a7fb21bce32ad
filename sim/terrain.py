"""The ground: a gentle slope with a smooth undulation, as a function and as a ray-casting mesh."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.mesh import Mesh, height_field
from sim.params import SiteParams


@dataclass(frozen=True)
class Terrain:
    """Ground height ``z = h(x, y)`` in ENU metres (the ENU origin is on the ground)."""

    slope: tuple[float, float]
    """d(up)/d(east), d(up)/d(north) [m/m]"""
    amplitude_m: float
    wavenumber: tuple[float, float]
    """angular wavenumbers of the undulation along east and north [rad/m]"""
    phase: tuple[float, float]

    @classmethod
    def from_params(cls, p: SiteParams, rng: np.random.Generator) -> "Terrain":
        k = 2 * np.pi / p.undulation_wavelength_m
        ang = rng.uniform(0, np.pi)
        return cls(tuple(p.slope), p.undulation_m, (k * np.cos(ang), k * 0.7 * np.sin(ang) + 0.3 * k),
                   tuple(rng.uniform(0, 2 * np.pi, 2)))

    def _wave(self, x, y):
        kx, ky = self.wavenumber
        px, py = self.phase
        return np.sin(kx * x + px), np.cos(ky * y + py), np.cos(kx * x + px), np.sin(ky * y + py)

    def height(self, x, y) -> np.ndarray:
        """Ground height at ENU ``(x, y)`` [m]; offset so that ``h(0, 0) = 0``."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        sx, cy, _, _ = self._wave(x, y)
        s0, c0, _, _ = self._wave(0.0, 0.0)
        return self.slope[0] * x + self.slope[1] * y + self.amplitude_m * (sx * cy - s0 * c0)

    def gradient(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """``(dh/dx, dh/dy)`` at ENU ``(x, y)`` [m/m]."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        sx, cy, cx, sy = self._wave(x, y)
        kx, ky = self.wavenumber
        return (self.slope[0] + self.amplitude_m * kx * cx * cy, self.slope[1] - self.amplitude_m * ky * sx * sy)

    def mesh(self, bounds: tuple[float, float, float, float], cell_m: float = 1.0) -> Mesh:
        """Height-field mesh over ENU ``bounds = (xmin, ymin, xmax, ymax)``."""
        x0, y0, x1, y1 = bounds
        xs = np.arange(x0, x1 + cell_m, cell_m)
        ys = np.arange(y0, y1 + cell_m, cell_m)
        X, Y = np.meshgrid(xs, ys)
        return height_field(xs, ys, self.height(X, Y))
