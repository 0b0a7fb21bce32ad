"""Tracks that jumped from one apple to its neighbour: one landmark becomes two.

A tracker sometimes hands a track over from an apple to the apple beside it (an identity switch: the two
boxes touch, one apple is hidden for a frame and its neighbour's box takes the track over). The landmark
then blends two apples. Its point lies between them. One of the two apples often has no landmark of its
own, and the other one may count twice. Under the fused poses no test can see this: a landmark's rays
miss its point by several pixels anyway. After a solve they meet it to about 2 px, and two apples a
fruit diameter apart differ by about 10 px at 2 m (fx 256 px).

The test, per landmark with at least ``2 * min_views`` observations, at the solved state:

1. **Where the track would have switched.** Its observations in time order, cut in two at every ``k``
   with at least ``min_views`` on each side (at most ``max_cuts`` cuts, evenly spread). Each part is
   triangulated alone (DLT through the solved poses, at most ``max_views`` views spread over time). The
   cut whose two points explain their parts best (least squared error, each error clipped at
   ``clip_px``) is the candidate. The residuals at the landmark's one point do not show the cut well: an
   offset along the direction of travel is mostly absorbed by a point at another depth.
2. **Whether it did.** The landmark is split at that cut when
   - each part's own point explains it (median error at most ``max_part_median_px``);
   - each part's boxes are mostly detections (a share of at least ``min_detected_share``; the tracker's
     table says which are): a track that lost its apple and drifts on boxes the tracker carried on without
     a detection has not found a neighbour. Without the tracker's table (or box sizes) nothing is split;
   - each part has at least ``min_parallax_deg`` between its first and last rays (its point is fixed);
   - the two points' images lie apart by ``min_separation_box_ratio`` to ``max_separation_box_ratio``
     times the median box size (median over the landmark's views). Two touching apples' images lie a
     fruit diameter apart; a leaf that hides part of one apple moves its box centre by less, and a tracker
     does not jump to an apple far from the box it followed;
   - the point of both parts together explains one of the parts worse than that part's own point, by
     more than ``min_rise_px``. This is the fragment rule's merge test of :mod:`stages.refine.pairing`
     reversed (that rule joins two fragments when neither rises by more than its ``max_increase_px``,
     1 px). ``min_rise_px`` lies above it, so that a split is not joined again in the next association
     round.

The part with more observations keeps the landmark's id; the other becomes a new landmark with a new
id, above every id of the run. Its prior point is its DLT point through the fused poses, as for any
landmark. A later solve places both.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from stages.common.projection import project, reprojection_px, to_camera
from stages.common.triangulation import dlt, normalise
from stages.refine.config import SwitchesConfig
from stages.refine.duplicates import by_landmark, spread_views
from stages.refine.problem import Problem
from stages.refine.state import State

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Switches:
    """Landmarks to split: ``landmark`` ``(S,)`` rows, ``moved`` one array per split of the observation rows
    that leave it for the new landmark, ``records`` one dict per split (id, cut frame, medians [px])."""

    landmark: np.ndarray
    moved: list[np.ndarray]
    records: list[dict]


def _parallax_deg(p: Problem, s: State, rows: np.ndarray, X: np.ndarray) -> float:
    """Angle between the first and the last view's ray to ``X`` [deg]."""
    a, b = X - s.t[p.obs_frame[rows[0]]], X - s.t[p.obs_frame[rows[-1]]]
    cos = a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def fit_errors(p: Problem, R: np.ndarray, t: np.ndarray, row_sets: list[np.ndarray]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DLT point ``(G, 3)`` [m] of each set of observation rows through poses ``R``, ``t``, the reprojection
    error ``(G, V)`` [px] of each row at it (inf: no point) and which entries are rows ``(G, V)``."""
    G = len(row_sets)
    V = max((len(r) for r in row_sets), default=0)
    idx = np.zeros((G, V), np.int64)
    mask = np.zeros((G, V), bool)
    for k, r in enumerate(row_sets):
        idx[k, :len(r)], mask[k, :len(r)] = r, True
    if G == 0:
        return np.zeros((0, 3)), np.zeros((0, 0)), mask
    f = p.obs_frame[idx]
    origin = np.stack([t[p.obs_frame[r]].mean(0) for r in row_sets])  # near the views: a well-scaled DLT
    K = p.intrinsics
    centre = t[f] - origin[:, None]
    X, ok = dlt(normalise(p.uv[idx], K.fx, K.fy, K.cx, K.cy), np.swapaxes(R[f], -1, -2), centre, mask)
    err = reprojection_px(K, to_camera(np.where(ok[:, None], X, 0.0)[:, None], R[f], centre), p.uv[idx])
    err[~ok] = np.inf
    return X + origin, err, mask


def _clipped_sse(p: Problem, s: State, row_sets: list[np.ndarray], clip_px: float, chunk: int = 2048
                 ) -> np.ndarray:
    """``(G,)``: each set's squared reprojection errors at its own DLT point through ``s``'s poses, each
    clipped at ``clip_px``, summed; in chunks of ``chunk`` sets, so that memory stays bounded (tens of MB)
    whatever the number of landmarks."""
    out = np.zeros(len(row_sets))
    for lo in range(0, len(row_sets), chunk):
        _, err, mask = fit_errors(p, s.R, s.t, row_sets[lo:lo + chunk])
        out[lo:lo + chunk] = np.where(mask, np.minimum(err, clip_px) ** 2, 0.0).sum(1)
    return out


def _cuts(n: int, min_side: int, cap: int) -> np.ndarray:
    """Candidate cuts of ``n`` time-ordered observations: ``min_side .. n - min_side``, at most ``cap``."""
    k = np.arange(min_side, n - min_side + 1)
    return k if len(k) <= cap else np.unique(np.round(np.linspace(k[0], k[-1], cap)).astype(np.int64))


def _masked_median(err: np.ndarray, mask: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        return np.nanmedian(np.where(mask, err, np.nan), axis=1)


def find_switches(p: Problem, s: State, config: SwitchesConfig) -> Switches:
    """The landmarks of ``p`` whose track switched apples, judged at the solved state ``s`` (module docstring)."""
    none = Switches(np.zeros(0, np.int64), [], [])
    if not config.enabled or p.n_landmarks == 0:
        return none
    if p.box_px is None or p.detected is None:
        log.info("refine: no box sizes or no tracker table: a switch of apples cannot be told from a partly "
                 "hidden apple or a drifting track; no landmark is split")
        return none
    order, start, count = by_landmark(p, by_time=True)
    cand = np.flatnonzero(count >= 2 * config.min_views)
    if not len(cand):
        return none
    # 1. each landmark's best cut: the two points that explain its two parts best (least clipped squared error)
    cuts = {j: _cuts(int(count[j]), config.min_views, config.max_cuts) for j in cand.tolist()}
    sets, owner = [], []
    for j, ks in cuts.items():
        rows = order[start[j]:start[j] + count[j]]
        for k in ks.tolist():
            sets += [spread_views(rows[:k], config.max_views), spread_views(rows[k:], config.max_views)]
            owner.append((j, k))
    cost = _clipped_sse(p, s, sets, config.clip_px)
    cost = cost[0::2] + cost[1::2]
    best: dict[int, tuple[float, int]] = {}
    for (j, k), c in zip(owner, cost.tolist(), strict=True):
        if j not in best or c < best[j][0]:
            best[j] = (c, k)
    # 2. the tests on each landmark's best cut: both parts alone, both together
    parts = [(order[start[j]:start[j] + k], order[start[j] + k:start[j] + count[j]]) for j, (_, k) in best.items()]
    spread = [(spread_views(a, config.max_views), spread_views(b, config.max_views)) for a, b in parts]
    X, err, mask = fit_errors(p, s.R, s.t, [x for pr in spread for x in pr] + [np.concatenate(pr) for pr in spread])
    n = len(parts)
    own_X = X[:2 * n].reshape(n, 2, 3)
    own_med = _masked_median(err[:2 * n], mask[:2 * n]).reshape(n, 2)
    landmark, moved, records = [], [], []
    for i, (j, (a, b)) in enumerate(zip(best, parts, strict=True)):
        if not (own_med[i].max() <= config.max_part_median_px):
            continue
        if min(p.detected[x].mean() for x in (a, b)) < config.min_detected_share:
            continue
        if min(_parallax_deg(p, s, x, own_X[i, q]) for q, x in enumerate((a, b))) < config.min_parallax_deg:
            continue
        rows = np.concatenate([a, b])
        sep = _separation_px(p, s, rows, own_X[i, 0], own_X[i, 1])
        box = np.median(p.box_px[rows])
        if not config.min_separation_box_ratio * box <= sep <= config.max_separation_box_ratio * box:
            continue
        # each part's median error at the point of both (the union's row: part a's views, then part b's)
        na, nb = len(spread[i][0]), len(spread[i][1])
        union = err[2 * n + i]
        rise = max(np.median(union[:na]) - own_med[i, 0], np.median(union[na:na + nb]) - own_med[i, 1])
        if not rise > config.min_rise_px:
            continue
        keep_first = len(a) >= len(b)
        landmark.append(j)
        moved.append(np.sort(b if keep_first else a))
        records.append({"landmark": int(p.landmark_id[j]), "cut_frame": int(p.frame_id[p.obs_frame[b[0]]]),
                        "views": [int(len(a)), int(len(b))],
                        "part_median_px": [round(float(m), 3) for m in own_med[i]],
                        "rise_px": round(float(rise), 3), "separation_px": round(float(sep), 3),
                        "apart_m": round(float(np.linalg.norm(own_X[i, 0] - own_X[i, 1])), 4)})
    return Switches(np.array(landmark, np.int64), moved, records)


def _separation_px(p: Problem, s: State, rows: np.ndarray, X1: np.ndarray, X2: np.ndarray) -> float:
    """Median distance between the images of ``X1`` and ``X2`` over the views of ``rows`` [px]."""
    f = p.obs_frame[rows]
    u1, _ = project(p.intrinsics, to_camera(X1[None], s.R[f], s.t[f]))
    u2, _ = project(p.intrinsics, to_camera(X2[None], s.R[f], s.t[f]))
    d = np.linalg.norm(u1 - u2, axis=1)
    return float(np.median(d)) if np.isfinite(d).all() else float("inf")


def split_landmarks(p: Problem, sw: Switches, first_new_id: int, max_views: int) -> tuple[Problem, np.ndarray]:
    """The problem with each switch's moved observations as a new landmark (ids from ``first_new_id`` up, or
    above the problem's largest id), appended after the existing rows (their rows stay as they are), and the
    new ids ``(S,)``; the new and the shortened landmarks' prior points are their DLT points through the fused
    poses of ``p``."""
    if not len(sw.landmark):
        return p, np.zeros(0, np.int64)
    base = max(int(first_new_id), int(p.landmark_id.max()) + 1 if p.n_landmarks else 0)
    new_rows = p.n_landmarks + np.arange(len(sw.landmark))
    obs_landmark = p.obs_landmark.copy()
    for row, moved in zip(new_rows.tolist(), sw.moved, strict=True):
        obs_landmark[moved] = row
    q = replace(p, landmark_id=np.concatenate([p.landmark_id, base + np.arange(len(sw.landmark))]),
                point=np.concatenate([p.point, np.full((len(sw.landmark), 3), np.nan)]), obs_landmark=obs_landmark)
    touched = np.concatenate([sw.landmark, new_rows])
    order, start, count = by_landmark(q, by_time=True)
    sets = [spread_views(order[start[j]:start[j] + count[j]], max_views) for j in touched.tolist()]
    X, _, _ = fit_errors(q, p.R, p.t, sets)
    point = q.point.copy()
    ok = np.isfinite(X).all(1)
    point[touched[ok]] = X[ok]
    # a part the fused poses cannot triangulate starts from the point it came from
    src = np.concatenate([sw.landmark, sw.landmark])
    point[touched[~ok]] = p.point[src[~ok]]
    return replace(q, point=point), q.landmark_id[new_rows]


__all__ = ["Switches", "find_switches", "fit_errors", "split_landmarks"]
