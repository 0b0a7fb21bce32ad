"""Mutual-best pairing of two landmarks of one apple on the refined poses: a broken track, the other row side.

After a solve, two landmarks are one apple seen in two pieces when no frame sees both (one apple gives one
box per frame; two neighbouring apples in view are seen together), they lie within their refined marginal
covariances of each other, they agree in size, and each is the other's best such partner (at most one
partner per landmark and round; nothing chains). Two kinds of pair are told apart by the direction the
landmarks are seen from (their mean horizontal viewing direction):

- *fragments* (seen from the same side, :func:`find_fragments`): a track that broke behind a leaf and
  restarted. The refined poses are consistent within a pass, so the union of both landmarks'
  observations, triangulated through them, must also explain each landmark (each one's median
  reprojection error rises by at most ``max_increase_px``); the pair with the smallest rise wins.
- *cross-side* (seen from opposite sides, :func:`find_cross_side`): the same apple seen from the next
  corridor. The two passes disagree by a misalignment that varies slowly along the row, so their
  landmarks cannot be judged by one point. The misalignment is estimated locally, robustly: the median
  offset of the mutual nearest cross-side landmark pairs within ``window_m``; a candidate's offset minus
  that median must then lie within the covariances (both landmarks' and the median's). Each landmark
  takes the best candidate only when the next best is clearly worse (``ambiguity_ratio``): in a cluster of
  touching apples several candidates fit alike, and none is taken.

A merged landmark enters the next solve, whose projection factors tie the fragments' frames together. A
cross-side pair is by default not merged but becomes a loop closure (``refine.association.cross_side.mode``,
:func:`stages.refine.graph.closure_factors`): a robust zero-offset factor between its two landmarks that
pulls the two passes into agreement and lets a wrong pair go as an outlier, without costing an apple.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import chi2

from stages.common.projection import to_camera
from stages.common.segments import segment_median
from stages.refine.config import CrossSideConfig, FragmentsConfig
from stages.refine.diagnostics import observation_errors_px
from stages.refine.duplicates import Duplicates, union_fit
from stages.refine.problem import Problem
from stages.refine.state import State


@dataclass(frozen=True)
class Views:
    """Per landmark ``(L,)``: unit mean horizontal viewing direction ``direction (L, 3)`` (camera towards
    landmark, ENU, zero up component; NaN without observations), log diameter ``log_d`` [ln m] (median
    over its views of box size times depth over focal length; NaN without box sizes) and median
    reprojection error ``own_px`` [px] at the state."""

    direction: np.ndarray
    log_d: np.ndarray
    own_px: np.ndarray


def landmark_views(p: Problem, s: State) -> Views:
    """:class:`Views` of every landmark of ``p`` at state ``s``."""
    L = p.n_landmarks
    d = s.X[p.obs_landmark] - s.t[p.obs_frame]
    d[:, 2] = 0.0
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    mean = np.stack([np.bincount(p.obs_landmark, weights=d[:, k], minlength=L) for k in range(3)], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = mean / np.linalg.norm(mean, axis=1, keepdims=True)
    log_d = np.full(L, np.nan)
    if p.box_px is not None:
        z = to_camera(s.X[p.obs_landmark], s.R[p.obs_frame], s.t[p.obs_frame])[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.log(p.box_px * z / np.sqrt(p.intrinsics.fx * p.intrinsics.fy))
        log_d = segment_median(v, p.obs_landmark, L, np.isfinite(v))
    own = segment_median(observation_errors_px(p, s), p.obs_landmark, L)
    return Views(direction, log_d, own)


def seen_together(p: Problem, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(P,)``: some frame observes both landmarks of pair ``(a[k], b[k])``."""
    key = np.unique(p.obs_landmark.astype(np.int64) * p.n_frames + p.obs_frame)
    order = np.argsort(p.obs_landmark, kind="stable")
    count = np.bincount(p.obs_landmark, minlength=p.n_landmarks)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    # every observation of a, looked up as an observation of b in the same frame
    pair = np.repeat(np.arange(len(a)), count[a])
    offs = np.arange(len(pair)) - np.repeat(np.cumsum(count[a]) - count[a], count[a])
    frames = p.obs_frame[order[np.repeat(start[a], count[a]) + offs]]
    probe = b[pair].astype(np.int64) * p.n_frames + frames
    hit = key[np.clip(np.searchsorted(key, probe), 0, max(len(key) - 1, 0))] == probe if len(key) else probe < 0
    out = np.zeros(len(a), bool)
    np.logical_or.at(out, pair, hit)
    return out


def mahalanobis2(d: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``d^T S^-1 d`` for stacks ``d (P, 3)``, ``S (P, 3, 3)``; ``inf`` where ``S`` is singular or not finite."""
    if not len(d):
        return np.zeros(0)
    ok = np.isfinite(S).all((1, 2)) & np.isfinite(d).all(1)
    out = np.full(len(d), np.inf)
    if ok.any():
        with np.errstate(all="ignore"):
            sol = np.linalg.pinv(S[ok]) @ d[ok][..., None]
        out[ok] = np.einsum("pi,pi->p", d[ok], sol[..., 0])
    return np.where(np.isfinite(out), out, np.inf)


def mutual_best(pairs: np.ndarray, score: np.ndarray, n: int) -> np.ndarray:
    """Rows of ``pairs (P, 2)`` whose two members are each other's lowest ``score`` (ties: lower row)."""
    if not len(pairs):
        return np.zeros(0, np.int64)
    best = np.full(n, -1, np.int64)
    order = np.lexsort((np.arange(len(pairs)), score))
    # both ends of each pair in score order: a landmark's first appearance is its best pair
    ends = pairs[order].reshape(-1)
    uniq, first = np.unique(ends, return_index=True)
    best[uniq] = np.repeat(order, 2)[first]
    k = np.arange(len(pairs))
    return k[(best[pairs[:, 0]] == k) & (best[pairs[:, 1]] == k)]


def second_best(pairs: np.ndarray, score: np.ndarray, n: int) -> np.ndarray:
    """``(P,)``: for each pair, the lower of its two members' second-lowest ``score`` (inf: none)."""
    lo = np.full(n, np.inf)
    lo2 = np.full(n, np.inf)
    for end in (0, 1):
        for j, v in zip(pairs[:, end].tolist(), score.tolist()):
            if v < lo[j]:
                lo2[j], lo[j] = lo[j], v
            elif v < lo2[j]:
                lo2[j] = v
    return np.minimum(lo2[pairs[:, 0]], lo2[pairs[:, 1]])


def _same_size(v: Views, a: np.ndarray, b: np.ndarray, max_log_ratio: float) -> np.ndarray:
    diff = np.abs(v.log_d[a] - v.log_d[b])
    return ~(diff > max_log_ratio)  # NaN (no box sizes): no evidence against


def _result(p: Problem, s: State, pairs: np.ndarray, tested: int, passed: int, max_views: int) -> Duplicates:
    """A :class:`Duplicates` of the pairs, survivor first (more observations, then the smaller id), each
    merge with the median reprojection error of each member at the union's DLT point [px]."""
    survivor = np.arange(p.n_landmarks)
    n_obs = np.bincount(p.obs_landmark, minlength=p.n_landmarks)
    groups = [np.array(sorted((x, y), key=lambda j: (-n_obs[j], p.landmark_id[j]))) for x, y in pairs.tolist()]
    _, med = union_fit(p, s, groups, max_views)
    merges = []
    for g, m in zip(groups, med, strict=True):
        survivor[g[1]] = g[0]
        merges.append({"kept": int(p.landmark_id[g[0]]), "merged": [int(p.landmark_id[g[1]])],
                       "union_median_px": [round(float(x), 3) for x in m[np.isfinite(m)]]})
    return Duplicates(survivor, groups, tested, passed, merges)


def _candidates(s: State, v: Views, radius_m: float, exclude: np.ndarray) -> np.ndarray:
    ok = np.flatnonzero(np.isfinite(s.X).all(1) & np.isfinite(v.direction).all(1) & ~exclude)
    if len(ok) < 2:
        return np.zeros((0, 2), np.int64)
    return ok[cKDTree(s.X[ok]).query_pairs(radius_m, output_type="ndarray")].reshape(-1, 2)


def find_fragments(p: Problem, s: State, cov: np.ndarray, config: FragmentsConfig,
                   exclude: np.ndarray | None = None) -> Duplicates:
    """Fragment pairs of ``p`` at the refined state ``s`` with marginal covariances ``cov (L, 3, 3)``
    [m^2] (module docstring); landmarks flagged in ``exclude`` take no part."""
    v = landmark_views(p, s)
    excl = np.zeros(p.n_landmarks, bool) if exclude is None else exclude
    pairs = _candidates(s, v, config.search_radius_m, excl)
    a, b = pairs[:, 0], pairs[:, 1]
    same_side = np.einsum("pi,pi->p", v.direction[a], v.direction[b]) >= 0.0
    m2 = mahalanobis2(s.X[b] - s.X[a], cov[a] + cov[b])
    ok = same_side & (m2 <= chi2.ppf(config.confidence, 3)) & _same_size(v, a, b, config.max_log_size_ratio)
    ok[ok] = ~seen_together(p, a[ok], b[ok])
    cand = pairs[ok]
    _, med = union_fit(p, s, list(cand), config.max_views)
    rise = (med - v.own_px[cand]).max(1) if len(cand) else np.zeros(0)
    fits = (rise <= config.max_increase_px) & (med.max(1) <= config.max_median_px) if len(cand) else rise > 0
    good, rise_good, m2_good = cand[fits], rise[fits], m2[ok][fits]
    k = mutual_best(good, rise_good, p.n_landmarks)
    # ambiguity: another candidate of either member that fits about as closely in 3D refuses the pair
    k = k[m2_good[k] * config.ambiguity_ratio <= second_best(good, m2_good, p.n_landmarks)[k]]
    return _result(p, s, good[k], len(pairs), int(fits.sum()), config.max_views)


def local_offsets(xyz: np.ndarray, direction: np.ndarray, axis: np.ndarray, search_m: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Mutual nearest cross-side pairs: their midpoints ``(K, 3)`` and offsets ``(K, 3)`` [m], each from
    the landmark seen looking along ``+axis`` to the one seen looking along ``-axis``."""
    pos = np.flatnonzero(direction @ axis > 0)
    neg = np.flatnonzero(direction @ axis < 0)
    if not len(pos) or not len(neg):
        return np.zeros((0, 3)), np.zeros((0, 3))
    dp, ip = cKDTree(xyz[neg]).query(xyz[pos], distance_upper_bound=search_m)
    _, jn = cKDTree(xyz[pos]).query(xyz[neg], distance_upper_bound=search_m)
    has = np.isfinite(dp)
    k = np.flatnonzero(has)
    mutual = k[jn[ip[k]] == k]
    a, b = pos[mutual], neg[ip[mutual]]
    return 0.5 * (xyz[a] + xyz[b]), xyz[b] - xyz[a]


def local_median(off: np.ndarray, near) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per neighbourhood ``near[k]`` (rows of ``off (K, 3)``): the median offset ``(P, 3)``, the spread about
    it (1.4826 x the median absolute deviation) ``(P, 3)`` and the neighbourhood's size ``(P,)``; NaN where a
    neighbourhood is empty."""
    support = np.fromiter(map(len, near), np.int64, len(near))
    rows = np.concatenate([np.asarray(n, np.int64) for n in near]) if support.sum() else np.zeros(0, np.int64)
    seg = np.repeat(np.arange(len(near)), support)
    est = np.stack([segment_median(off[rows, k], seg, len(near)) for k in range(3)], 1).reshape(-1, 3)
    dev = np.abs(off[rows] - est[seg])
    spread = 1.4826 * np.stack([segment_median(dev[:, k], seg, len(near)) for k in range(3)], 1).reshape(-1, 3)
    return est, spread, support


def row_normal(direction: np.ndarray) -> np.ndarray:
    """The dominant horizontal viewing axis (unit, ENU): rows of a block are parallel, so the cameras of
    every pass look across them, along this axis or against it."""
    d = direction[np.isfinite(direction).all(1)]
    if not len(d):
        return np.array([1.0, 0.0, 0.0])
    _, vec = np.linalg.eigh(d.T @ d)
    return vec[:, -1]


def find_cross_side(p: Problem, s: State, cov: np.ndarray, config: CrossSideConfig,
                    exclude: np.ndarray | None = None) -> Duplicates:
    """Cross-side pairs of ``p`` at the refined state ``s`` with marginal covariances ``cov (L, 3, 3)``
    [m^2] (module docstring); landmarks flagged in ``exclude`` take no part."""
    v = landmark_views(p, s)
    excl = np.zeros(p.n_landmarks, bool) if exclude is None else exclude
    axis = row_normal(v.direction)
    live = np.isfinite(s.X).all(1) & np.isfinite(v.direction).all(1)
    mid, off = local_offsets(s.X[live], v.direction[live], axis, config.offset_search_m)
    pairs = _candidates(s, v, config.search_radius_m, excl)
    if not len(pairs) or len(off) < config.min_support:
        return _result(p, s, np.zeros((0, 2), np.int64), len(pairs), 0, config.max_views)
    a, b = pairs[:, 0], pairs[:, 1]
    # orient every pair like the offsets: a seen looking along +axis, b against it
    flip = v.direction[a] @ axis < 0
    a, b = np.where(flip, b, a), np.where(flip, a, b)
    opposite = (v.direction[a] @ axis > 0) & (v.direction[b] @ axis < 0)
    centre = 0.5 * (s.X[a] + s.X[b])
    est, spread, support = local_median(off, cKDTree(mid).query_ball_point(centre, config.window_m))
    # the median of n offsets has variance (pi / 2) sigma^2 / n
    var_est = (np.pi / 2.0) * spread ** 2 / np.maximum(support, 1)[:, None]
    S = cov[a] + cov[b] + var_est[:, :, None] * np.eye(3)
    m2 = mahalanobis2(s.X[b] - s.X[a] - est, S)
    ok = opposite & (support >= config.min_support) & (m2 <= chi2.ppf(config.confidence, 3)) \
        & _same_size(v, a, b, config.max_log_size_ratio)
    ok[ok] = ~seen_together(p, a[ok], b[ok])
    # ambiguity: over every candidate within the gates, the best must beat the next best clearly
    cand, score = np.stack([a, b], 1)[ok], m2[ok]
    k = mutual_best(cand, score, p.n_landmarks)
    runner_up = second_best(cand, score, p.n_landmarks)[k]
    clear = score[k] * config.ambiguity_ratio <= runner_up
    k = k[clear]
    return _result(p, s, cand[k], len(pairs), int(ok.sum()), config.max_views)


def combine(p: Problem, parts: list[Duplicates]) -> Duplicates:
    """One :class:`Duplicates` from results on disjoint landmarks."""
    survivor = np.arange(p.n_landmarks)
    for d in parts:
        moved = d.survivor != np.arange(p.n_landmarks)
        survivor[moved] = d.survivor[moved]
    return Duplicates(survivor, [g for d in parts for g in d.groups], sum(d.tested for d in parts),
                      sum(d.passed for d in parts), [m for d in parts for m in d.merges])


__all__ = ["Views", "combine", "find_cross_side", "find_fragments", "landmark_views", "local_median", "local_offsets",
           "mahalanobis2", "mutual_best", "row_normal", "second_best", "seen_together"]
