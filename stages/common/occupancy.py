"""Height above the local ground, and the 2D occupancy grid of obstacle points for motion planning.

The ground height is the median height of ground points per ``cell_m`` square, empty squares taking their
nearest filled square's; a point's height above ground is its z minus the height of its square. A grid cell
is occupied when at least ``min_points`` points lie between ``min_height_m`` and ``max_height_m`` above the
ground. Everything is in ENU [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GroundHeight:
    """Median ground height per square: ``origin (2,)`` [m], ``cell_m`` [m], ``z (nx, ny)`` [m]."""

    origin: np.ndarray
    cell_m: float
    z: np.ndarray

    @classmethod
    def from_ground(cls, ground_xyz: np.ndarray, cell_m: float, extent_xy: np.ndarray | None = None) -> GroundHeight:
        """From ground points ``(G, 3)``; the grid covers them and ``extent_xy (N, 2)`` when given."""
        g = np.asarray(ground_xyz, np.float64).reshape(-1, 3)
        pts = g[:, :2] if extent_xy is None else np.vstack([g[:, :2], np.asarray(extent_xy).reshape(-1, 2)])
        if not len(g):
            origin = pts.min(0) if len(pts) else np.zeros(2)
            return cls(origin, cell_m, np.zeros((1, 1)))
        origin = pts.min(0)
        n = np.floor((pts.max(0) - origin) / cell_m).astype(int) + 1
        ij = np.floor((g[:, :2] - origin) / cell_m).astype(int)
        key = ij[:, 0] * n[1] + ij[:, 1]
        order = np.lexsort((g[:, 2], key))
        ks = key[order]
        first = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        cnt = np.diff(np.r_[first, len(ks)])
        med = g[order, 2][first + cnt // 2]
        z = np.full(n[0] * n[1], np.nan)
        z[ks[first]] = med
        if np.isnan(z).any():
            from scipy.spatial import cKDTree

            filled = np.flatnonzero(~np.isnan(z))
            empty = np.flatnonzero(np.isnan(z))
            pos = lambda k: np.stack([k // n[1], k % n[1]], 1)
            _, nearest = cKDTree(pos(filled)).query(pos(empty))
            z[empty] = z[filled[nearest]]
        return cls(origin, float(cell_m), z.reshape(n[0], n[1]))

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Ground height ``(N,)`` [m] under points ``xy (N, 2)`` (clamped to the grid)."""
        ij = np.floor((np.asarray(xy, np.float64).reshape(-1, 2) - self.origin) / self.cell_m).astype(int)
        i = np.clip(ij[:, 0], 0, self.z.shape[0] - 1)
        j = np.clip(ij[:, 1], 0, self.z.shape[1] - 1)
        return self.z[i, j]

    def above(self, xyz: np.ndarray) -> np.ndarray:
        """Height ``(N,)`` [m] of points ``(N, 3)`` above the ground."""
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        return xyz[:, 2] - self.at(xyz[:, :2])


@dataclass(frozen=True)
class OccupancyGrid:
    """Occupied cells: ``ix, iy (K,)`` from ``origin (2,)`` [m] at ``cell_m``; ``n_points (K,)``,
    ``max_height_m (K,)``; ``shape (nx, ny)`` of the full grid."""

    origin: np.ndarray
    cell_m: float
    shape: tuple[int, int]
    ix: np.ndarray
    iy: np.ndarray
    n_points: np.ndarray
    max_height_m: np.ndarray

    def centres(self) -> np.ndarray:
        """Cell centres ``(K, 2)`` [m, ENU]."""
        return self.origin + (np.stack([self.ix, self.iy], 1) + 0.5) * self.cell_m

    def raster(self) -> np.ndarray:
        """The grid as ``(ny, nx) uint8`` rows north to south (raster order): 1 occupied, 0 free."""
        r = np.zeros((self.shape[1], self.shape[0]), np.uint8)
        r[self.shape[1] - 1 - self.iy, self.ix] = 1
        return r


def occupancy_grid(xyz: np.ndarray, height: np.ndarray, cell_m: float, min_height_m: float, max_height_m: float,
                   min_points: int, origin: np.ndarray | None = None, extent: np.ndarray | None = None) -> OccupancyGrid:
    """The grid of points ``xyz (N, 3)`` with heights above ground ``height (N,)`` [m]; the grid spans
    ``origin`` to ``extent`` (both ``(2,)`` [m]) or the points."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if not len(xyz) and origin is None:
        z = np.zeros(0, np.int32)
        return OccupancyGrid(np.zeros(2), float(cell_m), (1, 1), z, z, z, np.zeros(0))
    o = xyz[:, :2].min(0) if origin is None else np.asarray(origin, float)
    top = xyz[:, :2].max(0) if extent is None else np.asarray(extent, float)
    shape = tuple(int(v) for v in np.floor((top - o) / cell_m).astype(int) + 1) if len(xyz) else (1, 1)
    band = (height >= min_height_m) & (height <= max_height_m)
    ij = np.floor((xyz[band, :2] - o) / cell_m).astype(np.int64)
    ok = (ij >= 0).all(1) & (ij[:, 0] < shape[0]) & (ij[:, 1] < shape[1])
    ij, h = ij[ok], height[band][ok]
    key = ij[:, 0] * shape[1] + ij[:, 1]
    cells, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    hmax = np.full(len(cells), -np.inf)
    np.maximum.at(hmax, inv, h)
    occ = cnt >= min_points
    cells = cells[occ]
    return OccupancyGrid(o, float(cell_m), shape, (cells // shape[1]).astype(np.int32),
                         (cells % shape[1]).astype(np.int32), cnt[occ].astype(np.int32), hmax[occ])
