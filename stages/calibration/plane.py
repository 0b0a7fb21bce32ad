"""The board's plane in a LiDAR scan: planes peeled off by RANSAC, the one segment of the board's size kept.

Frame: the scan's own (LiDAR) frame, the sensor at the origin. A return's range noise lies along its ray, so
the board's returns are moved onto the fitted plane along their rays (:meth:`BoardPlane.onto_plane`); that
removes the range noise from their in-plane positions.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from stages.calibration.board import BoardSpec
from stages.calibration.config import CalibrationConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BoardPlane:
    """The board's plane ``n . x + offset = 0``, ``n`` towards the sensor, and the board's returns."""

    normal: np.ndarray
    """``(3,)`` unit normal, pointing from the board towards the sensor"""
    offset_m: float
    """distance of the plane from the sensor [m] (> 0)"""
    origin: np.ndarray
    """``(3,)`` a point of the plane near the board's centre: origin of the in-plane coordinates [m]"""
    axes: np.ndarray
    """``(2, 3)`` in-plane unit axes e1, e2 with e1 x e2 = normal (right-handed, like the board frame)"""
    board_idx: np.ndarray
    """indices of the scan's returns on the board"""

    def signed_distance(self, xyz: np.ndarray) -> np.ndarray:
        """Distance in front of (> 0, sensor side) or behind (< 0) the plane ``(N,)`` [m]."""
        return xyz @ self.normal + self.offset_m

    def onto_plane(self, xyz: np.ndarray) -> np.ndarray:
        """In-plane coordinates ``(N, 2)`` where the rays from the sensor through ``xyz (N, 3)`` cross the
        plane [m]; NaN for rays parallel to it or crossing it behind the sensor."""
        u = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
        c = u @ self.normal
        lam = np.where(c < -1e-6, -self.offset_m / np.where(c < -1e-6, c, -1.0), np.nan)
        return (u * lam[:, None] - self.origin) @ self.axes.T

    def to_3d(self, uv: np.ndarray) -> np.ndarray:
        """Scan-frame points ``(N, 3)`` of in-plane coordinates ``(N, 2)`` [m]."""
        return self.origin + np.asarray(uv, float) @ self.axes


def find_board_plane(xyz: np.ndarray, board: BoardSpec, cfg: CalibrationConfig, rng: np.random.Generator, *,
                     source: str) -> BoardPlane:
    """The plane segment of ``xyz (N, 3)`` whose extent matches the board's; raises BoardNotFoundError.

    Planes are peeled off one after another (largest first: ground, wall, board...); each plane's inliers are
    split into connected segments, and the first segment of the board's width and height is the board.
    """
    from stages.calibration.errors import BoardNotFoundError

    xyz = np.asarray(xyz, float)
    remaining = np.arange(len(xyz))
    want = np.sort([board.width_m, board.height_m])
    seen = []
    for k in range(cfg.max_planes):
        if len(remaining) < 50:
            break
        inl = ransac_plane(xyz[remaining], cfg.plane_distance_m, cfg.plane_iterations, rng)
        for seg in segments(xyz[remaining[inl]], cfg.segment_gap_m):
            idx = remaining[inl[seg]]
            if len(idx) < 30:
                continue
            plane = _fit(xyz, idx)
            ext = np.sort(_extent(plane.onto_plane(xyz[idx])))
            seen.append(f"{ext[1]:.2f} x {ext[0]:.2f} m")
            if np.all(np.abs(ext - want) <= cfg.board_size_tolerance * want):
                log.debug("%s: board plane after %d planes, %d returns, %.2f x %.2f m", source, k + 1, len(idx),
                          ext[1], ext[0])
                return plane
        remaining = np.delete(remaining, inl)
    raise BoardNotFoundError(f"{source}: no plane segment of the board's size {want[1]:.2f} x {want[0]:.2f} m "
                             f"(+-{100 * cfg.board_size_tolerance:.0f} %) among {len(xyz)} returns; segments seen: "
                             f"{', '.join(seen[:6]) or 'none'}")


def ransac_plane(xyz: np.ndarray, distance_m: float, iterations: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the inliers (within ``distance_m``) of the plane through three points that has the most."""
    tri = xyz[rng.integers(0, len(xyz), size=(iterations, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n, p0 = n[ok] / norm[ok, None], tri[ok, 0]
    best, best_count = None, -1
    for chunk in range(0, len(n), 64):  # (64, N) distances at a time
        d = np.abs(xyz @ n[chunk:chunk + 64].T - np.sum(n[chunk:chunk + 64] * p0[chunk:chunk + 64], axis=1))
        counts = (d < distance_m).sum(axis=0)
        j = int(np.argmax(counts))
        if counts[j] > best_count:
            best, best_count = d[:, j] < distance_m, int(counts[j])
    return np.flatnonzero(best)


def segments(xyz: np.ndarray, gap_m: float) -> list[np.ndarray]:
    """Connected groups of ``xyz`` (points closer than ``gap_m`` joined), largest first, as index arrays."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(xyz).query_pairs(gap_m, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(xyz), len(xyz)))
    _, lab = connected_components(g, directed=False)
    order = np.argsort(-np.bincount(lab))
    return [np.flatnonzero(lab == c) for c in order]


def _fit(xyz: np.ndarray, idx: np.ndarray) -> BoardPlane:
    """Least-squares plane of the returns ``idx`` (SVD), normal towards the sensor, in-plane axes along the
    segment's principal directions."""
    p = xyz[idx]
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[2]
    if n @ c > 0:  # the sensor (origin) must be on the normal's side
        n = -n
    e1 = vt[0] - (vt[0] @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return BoardPlane(normal=n, offset_m=float(-n @ c), origin=c,
                      axes=np.stack([e1, e2]), board_idx=idx)


def _extent(uv: np.ndarray) -> np.ndarray:
    """Sides of the minimum-area rectangle around in-plane points ``(N, 2)`` [m]."""
    import cv2

    uv = uv[np.all(np.isfinite(uv), axis=1)]
    (_, _), (w, h), _ = cv2.minAreaRect(uv.astype(np.float32))
    return np.array([w, h], float)
