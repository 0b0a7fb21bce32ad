"""One-to-one re-identification of apples across two aligned dates, and whether the other date saw a place.

Candidates are the pairs within ``gate_m``; the cost of a pair is its squared distance in units of
``position_sigma_m`` plus a size term: its radius change against the block's median change (fruit grows by
about the same amount everywhere), in units of the two radii's combined sigma. The assignment minimises the
summed cost per connected group of candidates (Hungarian method), so a cluster of touching apples is
resolved as a whole and no apple of either date is used twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.changes.config import CoverageConfig, MatchConfig
from stages.common.projection import project, to_camera


@dataclass(frozen=True)
class Matches:
    """``ia, ib (k,)`` matched rows of dates A and B, ``distance_m (k,)``; ``block_growth_mm`` the median
    radius change of the confident pairs that set the size term."""

    ia: np.ndarray
    ib: np.ndarray
    distance_m: np.ndarray
    block_growth_mm: float


def block_growth_mm(a: np.ndarray, b: np.ndarray, ra_mm: np.ndarray, rb_mm: np.ndarray, gate_m: float) -> float:
    """Median radius change [mm] of the mutual-nearest pairs within half the gate (0 without any)."""
    from stages.changes.align import mutual_pairs

    ia, ib = mutual_pairs(a, b, gate_m / 2)
    return float(np.median(rb_mm[ib] - ra_mm[ia])) if len(ia) else 0.0


def match(a: np.ndarray, b: np.ndarray, ra_mm: np.ndarray, rb_mm: np.ndarray, sa_mm: np.ndarray,
          sb_mm: np.ndarray, cfg: MatchConfig) -> Matches:
    """Match aligned apples ``a (M, 3)``, ``b (N, 3)`` [m] with radii ``ra, rb`` and their sigmas ``sa, sb`` [mm]."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    z = np.zeros(0, np.int64)
    if not len(a) or not len(b):
        return Matches(z, z, np.zeros(0), 0.0)
    growth = block_growth_mm(a, b, ra_mm, rb_mm, cfg.gate_m)
    pairs = cKDTree(a).sparse_distance_matrix(cKDTree(b), cfg.gate_m, output_type="ndarray")
    if not len(pairs):
        return Matches(z, z, np.zeros(0), growth)
    i, j, d = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64), pairs["v"]
    sd = np.hypot(np.maximum(sa_mm[i], cfg.min_radius_sd_mm), np.maximum(sb_mm[j], cfg.min_radius_sd_mm))
    cost = (d / cfg.position_sigma_m) ** 2 + cfg.size_weight * ((rb_mm[j] - ra_mm[i] - growth) / sd) ** 2
    M = len(a)
    graph = coo_matrix((np.ones(len(i)), (i, M + j)), shape=(M + len(b), M + len(b)))
    _, comp = connected_components(graph, directed=False)
    ia, ib = _assign_groups(i, j, cost, comp[i])
    dist = np.linalg.norm(a[ia] - b[ib], axis=1)
    return Matches(ia, ib, dist, growth)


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
