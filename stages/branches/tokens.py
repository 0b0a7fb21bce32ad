"""Geometry tokens: adaptive cells of the map and their local covariance eigen-features (paper 000 Eq. 2-3).

A token is the mean of the map points in one cell; cells are ``near_cell_m`` wide close to the drive and grow
linearly with range to ``far_cell_m`` (in a few discrete sizes, so that each size is one regular grid). Its
neighbourhood is the at most ``neighbours`` nearest tokens within ``radius_cells`` of its cell side; the
eigenvalues ``λ1 >= λ2 >= λ3`` of their covariance give linearity, planarity and scattering, ``K / V`` the
density and ``K / neighbours`` the confidence (the share of the neighbourhood that was observed).

Everything is a function of the set of points, not of their order: a cell sums its points as integers
(micrometres), which is exact in any order, so a permuted input gives bit-identical tokens.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from stages.branches.config import TokenConfig

CELL_LEVELS = 4
"""discrete cell sizes between the near and the far cell [-]"""
FIXED_PER_M = 1e6
"""cells sum their points as integer micrometres [1/m]"""


@dataclass(frozen=True)
class Tokens:
    """``xyz (T, 3)`` [m, ENU] token centres, ``cell_m (T,)`` their cell side, ``n_points (T,)`` map points per
    token, ``range_m (T,)`` distance to the drive, ``point_token (N,)`` the token of each input point (in the
    input's order); features ``linearity``, ``planarity``, ``scattering`` (T,) [-], ``density (T,)`` [1/m^3],
    ``confidence (T,)`` [-], ``direction (T, 3)`` the unit principal axis (sign fixed: largest component > 0),
    ``n_neighbours (T,)``, ``radius_m (T,)`` the provisional radius ``sqrt(λ2 + λ3)`` [m] (points spread evenly
    round a circle of radius r have variance r²/2 along each of two orthogonal axes)."""

    xyz: np.ndarray
    cell_m: np.ndarray
    n_points: np.ndarray
    range_m: np.ndarray
    point_token: np.ndarray
    linearity: np.ndarray
    planarity: np.ndarray
    scattering: np.ndarray
    density: np.ndarray
    confidence: np.ndarray
    direction: np.ndarray
    n_neighbours: np.ndarray
    radius_m: np.ndarray

    def take(self, order: np.ndarray) -> Tokens:
        """The tokens in ``order`` (a permutation); ``point_token`` renumbered to match."""
        inv = np.empty(len(order), np.int64)
        inv[order] = np.arange(len(order))
        return Tokens(self.xyz[order], self.cell_m[order], self.n_points[order], self.range_m[order],
                      inv[self.point_token], self.linearity[order], self.planarity[order],
                      self.scattering[order], self.density[order], self.confidence[order], self.direction[order],
                      self.n_neighbours[order], self.radius_m[order])


def cell_sizes(range_m: np.ndarray, cfg: TokenConfig) -> np.ndarray:
    """Cell side ``(N,)`` [m] per point: near cell up to ``near_range_m``, far beyond ``far_range_m``, linear
    between, rounded to one of :data:`CELL_LEVELS` sizes."""
    span = max(cfg.far_range_m - cfg.near_range_m, 1e-9)
    t = np.clip((np.asarray(range_m) - cfg.near_range_m) / span, 0.0, 1.0)
    level = np.rint(t * (CELL_LEVELS - 1))
    return cfg.near_cell_m + (cfg.far_cell_m - cfg.near_cell_m) * level / (CELL_LEVELS - 1)


def cells(xyz: np.ndarray, range_m: np.ndarray, cfg: TokenConfig, factor: int = 1) -> tuple[np.ndarray, ...]:
    """Token centres ``(T, 3)``, cell sides ``(T,)``, point counts ``(T,)``, mean ranges ``(T,)`` and the
    token of every point ``(N,)``, tokens sorted by (cell size, cell index); with ``factor`` > 1 the cells are
    that many fine cells wide, each holding whole fine cells."""
    size = cell_sizes(range_m, cfg)
    if not len(xyz):
        z = np.zeros(0)
        return np.zeros((0, 3)), z, z.astype(np.int64), z, z.astype(np.int64)
    level = np.rint((size - cfg.near_cell_m) / max(cfg.far_cell_m - cfg.near_cell_m, 1e-12) * (CELL_LEVELS - 1))
    ijk = np.floor_divide(np.floor(xyz / size[:, None]).astype(np.int64), int(factor))
    ijk -= ijk.min(0)
    # one int64 key per cell: 2 bits of level, 20 bits per axis (21 km at 2 cm)
    key = (level.astype(np.int64) << 60) | (ijk[:, 0] << 40) | (ijk[:, 1] << 20) | ijk[:, 2]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    first = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    n = np.diff(np.r_[first, len(order)])
    # sums of integer micrometres are exact, so a cell's mean does not depend on the order of its points
    fixed = np.rint(np.c_[xyz, range_m] * FIXED_PER_M).astype(np.int64)[order]
    mean = np.add.reduceat(fixed, first, axis=0) / n[:, None] / FIXED_PER_M
    token = np.empty(len(order), np.int64)
    token[order] = np.repeat(np.arange(len(first)), n)
    return mean[:, :3], factor * size[order][first], n.astype(np.int64), mean[:, 3], token


def covariance_features(xyz: np.ndarray, cell_m: np.ndarray, cfg: TokenConfig, workers: int = -1,
                        chunk: int = 65536) -> tuple[np.ndarray, ...]:
    """Per token: linearity, planarity, scattering, density [1/m^3], confidence, unit direction ``(T, 3)``,
    neighbour count and provisional radius ``sqrt(λ2 + λ3)`` [m], from its at most ``neighbours`` nearest tokens within ``radius_cells * cell_m``; the
    neighbour search runs on ``workers`` threads (-1: all; the exact search gives the same result on any)."""
    T = len(xyz)
    k = min(cfg.neighbours, max(T, 1))
    out = [np.zeros(T) for _ in range(5)] + [np.zeros((T, 3)), np.zeros(T, np.int64), np.zeros(T)]
    if T == 0:
        return tuple(out)
    tree = cKDTree(xyz)
    radius = cfg.radius_cells * cell_m
    for a in range(0, T, chunk):
        b = min(a + chunk, T)
        dist, idx = tree.query(xyz[a:b], k=k, distance_upper_bound=float(radius[a:b].max()), workers=workers)
        dist, idx = dist.reshape(b - a, k), idx.reshape(b - a, k)
        ok = dist <= radius[a:b, None]
        p = xyz[np.where(ok, idx, 0)]
        K = ok.sum(1)
        mu = (p * ok[..., None]).sum(1) / K[:, None]
        d = (p - mu[:, None]) * ok[..., None]
        C = np.einsum("nki,nkj->nij", d, d) / K[:, None, None]
        w, v = np.linalg.eigh(C)
        l1 = np.maximum(w[:, 2], 1e-18)
        l2, l3 = np.maximum(w[:, 1], 0.0), np.maximum(w[:, 0], 0.0)
        out[0][a:b] = (l1 - l2) / l1
        out[1][a:b] = (l2 - l3) / l1
        out[2][a:b] = l3 / l1
        out[3][a:b] = K / (4.0 / 3.0 * np.pi * radius[a:b] ** 3)
        out[4][a:b] = K / cfg.neighbours
        out[5][a:b] = canonical_sign(v[:, :, 2])
        out[6][a:b] = K
        out[7][a:b] = np.sqrt(l2 + l3)
    return tuple(out)


def canonical_sign(u: np.ndarray) -> np.ndarray:
    """Axes ``(N, 3)`` flipped so that each one's largest-magnitude component is positive (an axis has no
    sign; this fixes one so that equal inputs give equal outputs)."""
    big = np.take_along_axis(u, np.abs(u).argmax(1)[:, None], 1)
    return u * np.where(big < 0, -1.0, 1.0)


def _coarse_features(xyz: np.ndarray, range_m: np.ndarray, f_token: np.ndarray, n_fine: int, cfg: TokenConfig,
                     workers: int) -> tuple[np.ndarray, ...]:
    """The features of the coarse cell (``coarse_factor`` fine cells wide) that holds each fine token."""
    c_centre, c_size, _, _, c_token = cells(xyz, range_m, cfg, cfg.coarse_factor)
    feats = covariance_features(c_centre, c_size, cfg, workers)
    # a coarse cell holds whole fine cells (integer division of the fine cell index), so every point of a fine
    # token writes the same coarse token here, whatever the order
    coarse_of = np.empty(n_fine, np.int64)
    coarse_of[f_token] = c_token
    return tuple(f[coarse_of] for f in feats)


def tokens(xyz: np.ndarray, range_m: np.ndarray, cfg: TokenConfig, workers: int = -1) -> Tokens:
    """The geometry tokens of map points ``xyz (N, 3)`` [m, ENU] at ranges ``range_m (N,)`` [m] from the drive:
    each token's features are those of the more linear of its two scales (its own neighbourhood and that of
    its coarse cell, when that has ``min_neighbours``), so that a branch thicker than the fine neighbourhood
    still reads as a line."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    range_m = np.asarray(range_m, np.float64)
    centre, size, n, rng, token = cells(xyz, range_m, cfg)
    fine = covariance_features(centre, size, cfg, workers)
    if len(centre) and cfg.coarse_factor > 1:
        coarse = _coarse_features(xyz, range_m, token, len(centre), cfg, workers)
        use = (coarse[0] > fine[0]) & (coarse[6] >= cfg.min_neighbours)
        fine = tuple(np.where(use.reshape((-1,) + (1,) * (f.ndim - 1)), c, f) for f, c in zip(fine, coarse))
    lin, plan, scat, dens, conf, direction, K, radius = fine
    return Tokens(centre, size, n, rng, token, lin, plan, scat, dens, conf, direction, K, radius)
