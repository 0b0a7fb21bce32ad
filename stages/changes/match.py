"""One-to-one re-identification of apples across two aligned dates, and whether the other date saw a place.

A pair's offset is split into the camera's depth direction (horizontal, from date A's nearest camera centre
to the apple), the horizontal lateral direction and up, each in units of its robust scatter over the two
maps' mutual-nearest pairs. Candidates lie within ``gate_sigmas`` of that Mahalanobis distance; a pair's cost
is its square plus a size term: its radius change against the block's median change (fruit grows by
about the same amount everywhere), in units of the two radii's combined sigma. The assignment minimises the
summed cost per connected group of candidates (Hungarian method), so a cluster of touching apples is
resolved as a whole and no apple of either date is used twice.

A second pass then takes the pairs that the gate left out because one date placed the apple poorly (a
landmark seen in few views lies several sigmas off): an apple left unmatched on both dates is paired with
its least-cost counterpart within the wider ``second_gate_sigmas`` when each is the other's least-cost
counterpart among *all* apples of its date, matched or not. A neighbour that already has its own pair
blocks the pair, so the pass cannot steal a matched apple's partner or join two apples beside a third.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from stages.changes.align import mutual_pairs
from stages.changes.config import CoverageConfig, MatchConfig
from stages.common.projection import project, to_camera

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Matches:
    """``ia, ib (k,)`` matched rows of dates A and B, ``distance_m (k,)``; ``block_growth_mm`` the median
    radius change of the confident pairs that set the size term; ``sigma_m (3,)`` the depth, lateral and
    vertical scatter of one pair."""

    ia: np.ndarray
    ib: np.ndarray
    distance_m: np.ndarray
    block_growth_mm: float
    sigma_m: np.ndarray


def block_growth_mm(a: np.ndarray, b: np.ndarray, ra_mm: np.ndarray, rb_mm: np.ndarray, gate_m: float) -> float:
    """Median radius change [mm] of the mutual-nearest pairs within ``gate_m`` (0 without any)."""
    ia, ib = mutual_pairs(a, b, gate_m)
    return float(np.median(rb_mm[ib] - ra_mm[ia])) if len(ia) else 0.0


def depth_axes(points: np.ndarray, camera_centres: np.ndarray) -> np.ndarray:
    """Unit horizontal direction ``(N, 2)`` from the nearest camera centre to each point (x east if none)."""
    from scipy.spatial import cKDTree

    out = np.tile([1.0, 0.0], (len(points), 1))
    if not len(camera_centres) or not len(points):
        return out
    _, k = cKDTree(camera_centres[:, :2]).query(points[:, :2])
    d = points[:, :2] - camera_centres[k, :2]
    n = np.linalg.norm(d, axis=1)
    ok = n > 1e-6
    out[ok] = d[ok] / n[ok, None]
    return out


def split(offset: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Offsets ``(k, 3)`` [m] as (depth, lateral, up) parts along horizontal depth directions ``(k, 2)``."""
    lateral = np.c_[-depth[:, 1], depth[:, 0]]
    return np.c_[np.einsum("ij,ij->i", offset[:, :2], depth), np.einsum("ij,ij->i", offset[:, :2], lateral),
                 offset[:, 2]]


def axis_sigmas(a: np.ndarray, b: np.ndarray, depth: np.ndarray, cfg: MatchConfig) -> np.ndarray:
    """Robust sd (1.4826 MAD) of the (depth, lateral, up) offsets of the mutual-nearest pairs [m]."""
    ia, ib = mutual_pairs(a, b, cfg.sigma_pairs_gate_m)
    if len(ia) < 10:
        return np.full(3, cfg.sigma_pairs_gate_m / 2)
    p = split(b[ib] - a[ia], depth[ia])
    mad = 1.4826 * np.median(np.abs(p - np.median(p, axis=0)), axis=0)
    return np.maximum(mad, cfg.min_position_sigma_m)


def match(a: np.ndarray, b: np.ndarray, ra_mm: np.ndarray, rb_mm: np.ndarray, sa_mm: np.ndarray,
          sb_mm: np.ndarray, depth: np.ndarray, cfg: MatchConfig) -> Matches:
    """Match aligned apples ``a (M, 3)``, ``b (N, 3)`` [m] with radii ``ra, rb`` and their sigmas ``sa, sb``
    [mm]; ``depth (M, 2)`` date A's horizontal depth direction at each of its apples."""
    z = np.zeros(0, np.int64)
    if not len(a) or not len(b):
        return Matches(z, z, np.zeros(0), 0.0, np.full(3, np.nan))
    sigma = axis_sigmas(a, b, depth, cfg)
    growth = block_growth_mm(a, b, ra_mm, rb_mm, cfg.sigma_pairs_gate_m / 2)
    costs = Costs(a, b, ra_mm, rb_mm, sa_mm, sb_mm, depth, sigma, growth)
    widest = max(cfg.gate_sigmas, cfg.second_gate_sigmas or 0.0)
    # one neighbour search for both passes: the first keeps the edges within its own gate
    i, j, m2, size2 = costs.edges(min(cfg.max_gate_m, widest * float(sigma.max())), cfg)
    ia, ib = _first_pass(i, j, m2, size2, len(a), len(b), cfg.gate_sigmas)
    if cfg.second_gate_sigmas is not None:
        ia, ib = _second_pass(ia, ib, i, j, m2 + size2, len(a), len(b), cfg.second_gate_sigmas)
    dist = np.linalg.norm(a[ia] - b[ib], axis=1)
    return Matches(ia, ib, dist, growth, sigma)


def _first_pass(i: np.ndarray, j: np.ndarray, m2: np.ndarray, size2: np.ndarray, n_a: int, n_b: int,
                gate: float) -> tuple[np.ndarray, np.ndarray]:
    """The least-cost one-to-one pairs among the edges ``(i, j)`` whose distance term ``m2`` is within ``gate``
    sigmas, per connected group of candidates (the cost adds the size term ``size2``)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    keep = m2 <= gate ** 2
    i, j, cost = i[keep], j[keep], m2[keep] + size2[keep]
    if not len(i):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    graph = coo_matrix((np.ones(len(i)), (i, n_a + j)), shape=(n_a + n_b, n_a + n_b))
    _, comp = connected_components(graph, directed=False)
    return _assign_groups(i, j, cost, comp[i])


@dataclass(frozen=True)
class Costs:
    """What a pair's cost is computed from: both dates' apples and radii, date A's depth axes, the per-axis
    scatter ``sigma (3,)`` [m] and the block growth [mm] (the arguments of :func:`match`)."""

    a: np.ndarray
    b: np.ndarray
    ra_mm: np.ndarray
    rb_mm: np.ndarray
    sa_mm: np.ndarray
    sb_mm: np.ndarray
    depth: np.ndarray
    sigma: np.ndarray
    growth_mm: float

    def edges(self, reach_m: float, cfg: MatchConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every pair ``(i, j)`` within ``reach_m``, its squared per-axis distance and its weighted squared
        size term."""
        from scipy.spatial import cKDTree

        pairs = cKDTree(self.a).sparse_distance_matrix(cKDTree(self.b), reach_m, output_type="ndarray")
        i, j = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
        m2 = ((split(self.b[j] - self.a[i], self.depth[i]) / self.sigma) ** 2).sum(1)
        sd = np.hypot(np.maximum(self.sa_mm[i], cfg.min_radius_sd_mm), np.maximum(self.sb_mm[j], cfg.min_radius_sd_mm))
        return i, j, m2, cfg.size_weight * ((self.rb_mm[j] - self.ra_mm[i] - self.growth_mm) / sd) ** 2


def _second_pass(ia: np.ndarray, ib: np.ndarray, i: np.ndarray, j: np.ndarray, cost: np.ndarray, n_a: int,
                 n_b: int, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """``ia, ib`` with the mutual least-cost pairs of apples unmatched on both dates added (module docstring),
    among the edges ``(i, j)`` of total ``cost``."""
    if not len(i):
        return ia, ib
    e = np.arange(len(i))
    free_a = np.ones(n_a, bool)
    free_a[ia] = False
    free_b = np.ones(n_b, bool)
    free_b[ib] = False
    take = (_least(i, cost, n_a)[i] == e) & (_least(j, cost, n_b)[j] == e) & free_a[i] & free_b[j] & \
        (cost <= gate ** 2)
    log.debug("changes: second pass adds %d pairs to %d", int(take.sum()), len(ia))
    ia, ib = np.r_[ia, i[take]], np.r_[ib, j[take]]
    o = np.argsort(ia, kind="stable")
    return ia[o], ib[o]


def _least(rows: np.ndarray, cost: np.ndarray, n: int) -> np.ndarray:
    """For each of ``n`` rows, the index of its least-cost edge among ``rows (E,)`` (-1 without one)."""
    order = np.lexsort((cost, rows))
    first = order[np.r_[True, rows[order][1:] != rows[order][:-1]]]
    out = np.full(n, -1, np.int64)
    out[rows[first]] = first
    return out


def _assign_groups(i: np.ndarray, j: np.ndarray, cost: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-cost one-to-one pairs of each group of candidate edges ``(i, j, cost)``."""
    from scipy.optimize import linear_sum_assignment

    order = np.argsort(group, kind="stable")
    i, j, cost, group = i[order], j[order], cost[order], group[order]
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    out_a, out_b = [], []
    for s, e in zip(starts, np.r_[starts[1:], len(group)], strict=True):  # groups are small: a few apples each
        ui, ri = np.unique(i[s:e], return_inverse=True)
        uj, rj = np.unique(j[s:e], return_inverse=True)
        if len(ui) == 1 or len(uj) == 1:  # a star: its cheapest edge
            k = s + int(np.argmin(cost[s:e]))
            out_a.append(i[k])
            out_b.append(j[k])
            continue
        big = float(cost[s:e].max()) * 10 + 1.0  # a non-edge costs more than any edge, so it is chosen last
        C = np.full((len(ui), len(uj)), big)
        C[ri, rj] = cost[s:e]
        r, c = linear_sum_assignment(C)
        ok = C[r, c] < big
        out_a.extend(ui[r[ok]].tolist())
        out_b.extend(uj[c[ok]].tolist())
    ia, ib = np.array(out_a, np.int64), np.array(out_b, np.int64)
    o = np.argsort(ia, kind="stable")
    return ia[o], ib[o]


def seen_by(points: np.ndarray, R_wc: np.ndarray, centre: np.ndarray, K, cfg: CoverageConfig) -> np.ndarray:
    """Whether each of ``points (N, 3)`` [m, ENU] lies in the image of at least ``min_frames`` of the camera
    poses ``R_wc (F, 3, 3)``, ``centre (F, 3)`` within ``max_depth_m`` (occlusion not modelled)."""
    count = np.zeros(len(points), np.int64)
    if not len(points):
        return count >= cfg.min_frames
    for R, c in zip(R_wc, centre, strict=True):  # one vectorised projection per frame, never per point
        uv, z = project(K, to_camera(points, R, c))
        with np.errstate(invalid="ignore"):
            count += (z > 0) & (z <= cfg.max_depth_m) & (uv[:, 0] >= 0) & (uv[:, 0] < K.width) & \
                (uv[:, 1] >= 0) & (uv[:, 1] < K.height)
    return count >= cfg.min_frames
