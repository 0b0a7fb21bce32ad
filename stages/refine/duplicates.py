"""Duplicate landmarks on the refined poses: two landmarks that are one apple become one.

One apple can end up as two landmarks: its track broke (hidden behind a leaf for longer than a track
coasts) and a new one started, the detector split it into two boxes that two tracks followed side by
side, or the other side of the row saw it again. Each counts the apple twice. Triangulation's
duplicate merging (:mod:`stages.triangulate.duplicates`) can only merge landmarks a fraction of a fruit apart,
because under the fused poses (errors of tens of centimetres, degrees) a landmark is uncertain by about
the spacing of neighbouring apples. After refinement the poses agree with every landmark's observations
to about 2 px, so the observations themselves can decide:

two landmarks closer than ``search_radius_m`` are one apple when the union of their observations,
triangulated (DLT) through the refined poses, explains each of them: each landmark's observations
reproject at the union point with a median error of at most ``max_median_px`` and at most
``max_increase_px`` above their median at the landmark's own point. Two distinct apples are
at least a fruit diameter apart (8 cm is 10 px at 2 m for the demo's fx of 256 px) and, seen over the tens
of degrees of parallax of a pass, no single point explains both tracks' rays.

Pairs that pass are merged best first into groups in which every pair passed (no chaining through a
middle landmark). The survivor is the member with the most observations (then the smallest id); the
merged landmark's prior point is the DLT point of the union under the fused poses, as for any landmark.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from stages.common.projection import reprojection_px, to_camera
from stages.common.segments import segment_median
from stages.common.triangulation import dlt, normalise
from stages.refine.config import DuplicatesConfig
from stages.refine.diagnostics import observation_errors_px
from stages.refine.problem import Problem
from stages.refine.state import State


@dataclass(frozen=True)
class Duplicates:
    """``survivor`` ``(L,)``: the landmark row each landmark row joins (itself when it stays alone);
    ``groups``: the rows of each group of two or more, survivor first; ``tested``: candidate pairs within
    the search radius; ``passed``: pairs whose union passed; ``merges``: one record per group (ids, median
    reprojection [px] of each member at the union point)."""

    survivor: np.ndarray
    groups: list[np.ndarray]
    tested: int
    passed: int
    merges: list[dict]


def by_landmark(p: Problem, by_time: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observation rows sorted by landmark (then, with ``by_time``, by their frame's time; else in row order),
    with each landmark's start and count in that order."""
    order = np.lexsort((p.stamp_ns[p.obs_frame], p.obs_landmark)) if by_time else np.argsort(p.obs_landmark,
                                                                                             kind="stable")
    count = np.bincount(p.obs_landmark, minlength=p.n_landmarks)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    return order, start, count


def spread_views(rows: np.ndarray, cap: int) -> np.ndarray:
    """At most ``cap`` of ``rows``, evenly spread over them (a track's views in time order)."""
    if len(rows) <= cap:
        return rows
    return rows[np.round(np.linspace(0, len(rows) - 1, cap)).astype(np.int64)]


def union_fit(p: Problem, s: State, groups: list[np.ndarray], max_views: int) -> tuple[np.ndarray, np.ndarray]:
    """DLT point ``(G, 3)`` of each group's observations through the poses of ``s`` and the median
    reprojection error ``(G, M)`` [px] of each member's observations at that point (``M``: the largest
    group; NaN past a group's members; inf: no point). Each member keeps at most ``max_views`` views, spread
    over time, so a long track cannot outvote a short one."""
    G = len(groups)
    if G == 0:
        return np.zeros((0, 3)), np.zeros((0, 0))
    order, start, count = by_landmark(p)
    rows, who = [], []
    for g in groups:
        r = [spread_views(order[start[j]:start[j] + count[j]], max_views) for j in g]
        rows.append(np.concatenate(r))
        who.append(np.repeat(np.arange(len(g)), [len(x) for x in r]))
    V, M = max(len(r) for r in rows), max(len(g) for g in groups)
    idx = np.zeros((G, V), np.int64)
    member = np.full((G, V), -1, np.int64)
    for k, (r, w) in enumerate(zip(rows, who, strict=True)):
        idx[k, :len(r)], member[k, :len(r)] = r, w
    mask = member >= 0
    i = p.intrinsics
    f = p.obs_frame[idx]
    origin = np.stack([s.X[g].mean(0) for g in groups])
    centre = s.t[f] - origin[:, None]
    R_cw = np.swapaxes(s.R[f], -1, -2)
    xn = normalise(p.uv[idx], i.fx, i.fy, i.cx, i.cy)
    X, ok = dlt(xn, R_cw, centre, mask)
    Xc = to_camera(np.where(ok[:, None], X, 0.0)[:, None], s.R[f], centre)
    err = reprojection_px(i, Xc, p.uv[idx])
    med = np.full((G, M), np.nan)
    for j in range(M):
        sel = member == j
        has = sel.any(1)
        with np.errstate(all="ignore"):
            med[has, j] = np.nanmedian(np.where(sel, err, np.nan)[has], axis=1)
    med[~ok] = np.inf
    return X + origin, med


def find_duplicates(p: Problem, s: State, config: DuplicatesConfig) -> Duplicates:
    """Which landmarks of ``p`` are one apple, judged at the refined state ``s`` (module docstring)."""
    L = p.n_landmarks
    survivor = np.arange(L)
    if L < 2:
        return Duplicates(survivor, [], 0, 0, [])
    pairs = cKDTree(s.X).query_pairs(config.search_radius_m, output_type="ndarray")
    if not len(pairs):
        return Duplicates(survivor, [], 0, 0, [])
    own = segment_median(observation_errors_px(p, s), p.obs_landmark, p.n_landmarks)
    _, med = union_fit(p, s, list(pairs), config.max_views)
    worst = med.max(1)
    ok = (worst <= config.max_median_px) & ((med - own[pairs]).max(1) <= config.max_increase_px)
    good = pairs[ok]
    passed = {(int(a), int(b)) for a, b in good}
    n_obs = np.bincount(p.obs_landmark, minlength=L)
    members: dict[int, list[int]] = {}
    root = np.arange(L)
    for a, b in good[np.argsort(worst[ok], kind="stable")]:
        ra, rb = int(root[a]), int(root[b])
        if ra == rb:
            continue
        A, B = members.get(ra, [ra]), members.get(rb, [rb])
        if not all((min(x, y), max(x, y)) in passed for x in A for y in B):
            continue
        members[ra] = A + B
        members.pop(rb, None)
        root[B] = ra
    merges, groups = [], []
    for m in members.values():
        m = np.array(sorted(m, key=lambda j: (-n_obs[j], p.landmark_id[j])))
        survivor[m] = m[0]
        groups.append(m)
        merges.append({"kept": int(p.landmark_id[m[0]]), "merged": p.landmark_id[m[1:]].tolist()})
    _, gmed = union_fit(p, s, groups, config.max_views)
    for e, g in zip(merges, gmed, strict=True):
        e["union_median_px"] = [round(float(x), 3) for x in g[np.isfinite(g)]]
    return Duplicates(survivor, groups, int(len(pairs)), int(ok.sum()), merges)


def merge_landmarks(p: Problem, a: Duplicates, max_views: int) -> Problem:
    """The problem with each group of ``a`` as one landmark (the survivor's id), its observations the union
    and its prior point the union's DLT point through the fused poses of ``p``."""
    keep = np.flatnonzero(a.survivor == np.arange(p.n_landmarks))
    new_row = np.full(p.n_landmarks, -1, np.int64)
    new_row[keep] = np.arange(len(keep))
    point = p.point[keep].copy()
    if a.groups:
        fused = State(p.R, p.t, p.point)
        X, med = union_fit(p, fused, a.groups, max_views)
        for g, x, m in zip(a.groups, X, med, strict=True):
            if not np.isinf(m).any() and np.isfinite(x).all():
                point[new_row[g[0]]] = x
    return replace(p, landmark_id=p.landmark_id[keep], point=point,
                   obs_landmark=new_row[a.survivor[p.obs_landmark]])


__all__ = ["Duplicates", "by_landmark", "find_duplicates", "merge_landmarks", "spread_views", "union_fit"]
