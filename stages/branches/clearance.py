"""Signed clearance of the capsules to the vehicle's swept volume (paper 000 Eq. 6).

The swept volume is the union of the configured boxes placed at every refined pose. The vehicle frame at a
pose has x along the drive (the horizontal chord through the poses ``heading_window_m`` before and after),
z up (ENU) and y left; its origin is the camera centre minus ``camera_in_vehicle_m`` in that frame. A
capsule's clearance is ``d = min ‖c - x‖ - r - m`` over its centreline points ``c`` (every
``sample_step_m``) and the volume's points ``x`` (0 inside a box).

Only poses that can hold the nearest box are compared: a box's distance is at most the distance to its
centre, and at least that minus its half-diagonal, so poses whose box centre is farther than the nearest
centre plus the half-diagonal are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from stages.branches.config import VehicleConfig


@dataclass(frozen=True)
class Sweep:
    """Vehicle frames along the drive: ``origin (P, 3)`` [m, ENU], ``R (P, 3, 3)`` vehicle-to-ENU rotations,
    ``stamp_ns (P,)``."""

    origin: np.ndarray
    R: np.ndarray
    stamp_ns: np.ndarray


def headings(centres: np.ndarray, window_m: float) -> np.ndarray:
    """Unit horizontal drive direction ``(P, 3)`` at each pose: the chord between the points of the path
    ``window_m`` before and after it (by distance driven); a path that never moves heads east."""
    c = np.asarray(centres, np.float64)
    step = np.linalg.norm(np.diff(c[:, :2], axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(step)]
    if s[-1] <= 0:
        return np.tile([1.0, 0.0, 0.0], (len(c), 1))
    keep = np.r_[True, step > 0]
    at = lambda q: np.stack([np.interp(q, s[keep], c[keep, k]) for k in range(2)], 1)
    d = at(s + window_m) - at(s - window_m)
    d = np.c_[d, np.zeros(len(d))]
    n = np.linalg.norm(d, axis=1)
    ok = n > 0
    idx = np.maximum.accumulate(np.where(ok, np.arange(len(d)), 0))  # a standstill keeps the last heading
    first = int(np.argmax(ok))
    idx[:first] = first
    return d[idx] / n[idx, None]


def sweep(centres: np.ndarray, stamp_ns: np.ndarray, cfg: VehicleConfig) -> Sweep:
    """The vehicle frames at the poses ``centres (P, 3)`` [m, ENU] (in stamp order)."""
    fwd = headings(centres, cfg.heading_window_m)
    up = np.tile([0.0, 0.0, 1.0], (len(fwd), 1))
    left = np.cross(up, fwd)
    R = np.stack([fwd, left, up], axis=2)
    origin = np.asarray(centres, np.float64) - R @ np.asarray(cfg.camera_in_vehicle_m, np.float64)
    return Sweep(origin, R, np.asarray(stamp_ns, np.int64))


def box_distance(q: np.ndarray, sw: Sweep, pose: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance ``(n,)`` [m] of points ``q (n, 3)`` to the box ``[lo, hi]`` at poses ``pose (n,)`` (0 inside)."""
    local = np.einsum("nji,nj->ni", sw.R[pose], q - sw.origin[pose])
    return np.linalg.norm(np.maximum(np.maximum(lo - local, local - hi), 0.0), axis=1)


def volume_distance(q: np.ndarray, sw: Sweep, cfg: VehicleConfig, chunk: int = 4096
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Distance ``(n,)`` [m] of points ``q (n, 3)`` [m, ENU] to the swept volume and the pose ``(n,)`` of the
    nearest box (-1 without poses)."""
    q = np.asarray(q, np.float64).reshape(-1, 3)
    best = np.full(len(q), np.inf)
    at = np.full(len(q), -1, np.int64)
    if not len(sw.origin) or not len(q):
        return best, at
    for box in cfg.boxes:
        lo, hi = np.asarray(box.min_m, np.float64), np.asarray(box.max_m, np.float64)
        centre = sw.origin + sw.R @ ((lo + hi) / 2)
        half_diag = float(np.linalg.norm(hi - lo) / 2)
        tree = cKDTree(centre)
        for a in range(0, len(q), chunk):
            qa = q[a:a + chunk]
            near, _ = tree.query(qa)
            lists = tree.query_ball_point(qa, near + half_diag)
            n = np.fromiter(map(len, lists), np.int64, len(lists))
            who = np.repeat(np.arange(len(qa)), n)
            pose = np.fromiter(chain.from_iterable(lists), np.int64, int(n.sum()))
            d = box_distance(qa[who], sw, pose, lo, hi)
            # the nearest box of each point: smallest distance, then lowest pose index
            order = np.lexsort((pose, d, who))
            first = order[np.r_[True, who[order][1:] != who[order][:-1]]]
            better = d[first] < best[a + who[first]]
            best[a + who[first][better]] = d[first][better]
            at[a + who[first][better]] = pose[first][better]
    return best, at


def centreline_samples(start: np.ndarray, end: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along each segment every ``step_m`` or closer (both ends included) and their segment ``(n,)``."""
    length = np.linalg.norm(end - start, axis=1)
    n = np.maximum(np.ceil(length / step_m).astype(np.int64) + 1, 2)
    seg = np.repeat(np.arange(len(start)), n)
    t = (np.arange(n.sum()) - np.repeat(np.r_[0, np.cumsum(n)[:-1]], n)) / np.repeat(n - 1, n)
    return start[seg] + t[:, None] * (end - start)[seg], seg


def clearance(start: np.ndarray, end: np.ndarray, radius: np.ndarray, sw: Sweep, cfg: VehicleConfig
              ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6 per segment: ``d = min ‖c - x‖ - r - m`` [m] ``(C,)`` and the stamp [ns] of the pose of the
    closest approach ``(C,)`` (-1 without poses)."""
    C = len(start)
    if C == 0:
        return np.zeros(0), np.zeros(0, np.int64)
    pts, seg = centreline_samples(start, end, cfg.sample_step_m)
    dist, pose = volume_distance(pts, sw, cfg)
    order = np.lexsort((np.arange(len(seg)), dist, seg))
    first = order[np.r_[True, seg[order][1:] != seg[order][:-1]]]
    d = dist[first] - radius - cfg.margin_m
    stamp = np.where(pose[first] >= 0, sw.stamp_ns[np.maximum(pose[first], 0)], -1) if len(sw.stamp_ns) else \
        np.full(C, -1, np.int64)
    return d, stamp.astype(np.int64)
