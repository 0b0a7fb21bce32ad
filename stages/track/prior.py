"""Per-track motion state: where each track's points move next frame, and where its apple should be.

The *step* moves image points from the previous frame to this one
(``MotionPriorConfig.mode``): ``poses`` as static world points at the track's
depth under the relative camera pose (the depth is the camera-to-row distance
until the track's detections triangulate it), ``velocity`` by the track's image
velocity, ``none`` not at all. Where a frame pair has no poses, ``poses`` steps
by the velocity.

Each track also carries an *anchor*: where its apple is expected in the current
frame, set by its last detection and moved by the step every frame since — never
by the flow, so a flow that drifts onto a leaf sliding over the apple strays from
it. The tracker corrects the step of every anchor by the frame's consensus
(:func:`frame_consensus`: the offsets between the flow and the step over the
tracks it follows, fitted as a shift plus a term in inverse depth): the fused
poses' frame-to-frame error and the camera's own vibration move all apples alike
(rotation) or by the inverse of their depth (translation), and the consensus
measures exactly that.

The anchor is only as good as the track's depth: a depth error adds up, frame by
frame, to an error along the image motion. Each anchor therefore carries a
*spread*, the displacement that a relative depth error of ``coast_depth_error``
would have added up to since the last detection (stepped alongside the anchor);
the tracker measures match distances from that segment rather than from the
anchor point (:func:`stages.track.assign.segment_distance`).

Only detection-refreshed observations update the anchor, the triangulation and
the velocity, so flow drift never leaks into them.
"""

from __future__ import annotations

import numpy as np

from schemas.types import Intrinsics
from stages.common.poses import Poses
from stages.common.projection import pixel_rays, world_rays
from stages.track.config import MotionPriorConfig
from stages.track.rays import RayTriangulator


def frame_consensus(offset: np.ndarray, depth: np.ndarray, min_tracks: int,
                    iterations: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """This frame's pose error in the image, ``(shift (2,), trans (2,))``: a point at depth ``z`` [m] is
    displaced by ``shift + trans / z`` [px] from where the fused poses put it.

    ``offset (m, 2)`` [px] is the flow minus the pose step of each followed track, ``depth (m,)`` [m] its
    depth. A small rotation error of the camera shifts every apple alike, a small translation error
    ``dt`` by ``f dt / z``: the offsets are fitted as ``shift + trans / z`` per image axis by
    iteratively reweighted least squares (Tukey's biweight), so that a near apple takes the larger share
    of a translation jitter and flows that follow leaves drop out.
    With fewer than ``2 * min_tracks`` tracks of finite depth, or depths too alike to separate the two
    terms (inverse depths within 5 % of their median), ``trans`` is 0 and ``shift`` the median offset.
    """
    offset = np.asarray(offset, np.float64).reshape(-1, 2)
    depth = np.asarray(depth, np.float64).reshape(-1)
    shift = np.median(offset, axis=0)
    zero = np.zeros(2)
    fin = np.isfinite(depth) & (depth > 0)
    if fin.sum() < 2 * min_tracks:
        return shift, zero
    q = 1.0 / depth[fin]
    r = offset[fin]
    q0 = np.median(q)
    x = q - q0
    if np.median(np.abs(x)) < 0.05 * q0:
        return shift, zero
    res = r - shift
    for _ in range(iterations):
        # Tukey biweights at 4.685 robust sigmas (MAD, at least half a pixel) of the last residuals, the
        # first from the median shift: a flow dragged onto a leaf gets no weight
        sigma = np.maximum(1.4826 * _column_median(np.abs(res - _column_median(res))), 0.5)
        a = res / (4.685 * sigma)
        w = np.where(np.abs(a) < 1.0, (1.0 - a ** 2) ** 2, 0.0)
        if ((w > 0).sum(axis=0) < 2 * min_tracks).any():
            return shift, zero
        coef = _weighted_line(x, r, w)
        res = r - coef[0] - x[:, None] * coef[1]
    # a + b (1/z - q0) = (a - b q0) + b / z
    return coef[0] - coef[1] * q0, coef[1]


def _column_median(v: np.ndarray) -> np.ndarray:
    """``np.median(v, axis=0)`` of a finite ``(m, 2)`` array, from one sort (the same value: the middle element,
    or half the sum of the two middle ones; a tenth of ``np.median``'s cost on the few rows of a frame)."""
    s = np.sort(v, axis=0)
    m = len(s)
    return 0.5 * (s[(m - 1) // 2] + s[m // 2])


def _weighted_line(x: np.ndarray, r: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares ``r[:, k] ~ a_k + b_k x`` for both image axes at once: ``[[a_u, a_v], [b_u, b_v]]``.

    The 2x2 normal equations per axis, solved in closed form (what a per-axis ``lstsq`` of the weighted design
    ``[1, x]`` solves, without its SVD per call). ``x`` is centred on its median and, by the caller's check,
    spread over at least 5 % of it, and every axis keeps at least ``2 * min_tracks`` weighted rows, so the
    determinant ``S0 S2 - S1^2`` (the weighted variance of ``x`` times ``S0^2``) is positive unless every
    weighted row has the same ``x``; then the minimum-norm solution of ``lstsq`` is taken.
    """
    wr = w * r
    s0, s1, s2 = w.sum(axis=0), x @ w, (x * x) @ w
    t0, t1 = wr.sum(axis=0), x @ wr
    det = s0 * s2 - s1 * s1
    if (det <= 1e-12 * s0 * s2).any():
        X = np.stack([np.ones_like(x), x], axis=1)
        return np.stack([np.linalg.lstsq(X * np.sqrt(w[:, k])[:, None], r[:, k] * np.sqrt(w[:, k]), rcond=None)[0]
                         for k in range(2)], axis=1)
    return np.stack([(s2 * t0 - s1 * t1) / det, (s0 * t1 - s1 * t0) / det])


class MotionPrior:
    """Depth [m], triangulation, image velocity [px/frame] and anchor [px] of every live track."""

    def __init__(self, config: MotionPriorConfig, K: Intrinsics):
        self.cfg = config
        self.K = K
        self.depth = np.zeros(0)
        self.vel = np.zeros((0, 2))
        self.anchor = np.zeros((0, 2))
        self.last_uv = np.zeros((0, 2))
        self.last_frame = np.zeros(0, np.int64)
        self.spread = np.zeros((0, 2))
        self.tri = RayTriangulator()

    def __len__(self) -> int:
        return len(self.depth)

    def extend(self, n: int) -> None:
        """Append ``n`` new tracks at the initial depth with unknown velocity and anchor."""
        self.depth = np.concatenate([self.depth, np.full(n, self.cfg.initial_depth_m)])
        self.vel = np.concatenate([self.vel, np.full((n, 2), np.nan)])
        self.anchor = np.concatenate([self.anchor, np.full((n, 2), np.nan)])
        self.last_uv = np.concatenate([self.last_uv, np.full((n, 2), np.nan)])
        self.last_frame = np.concatenate([self.last_frame, np.zeros(n, np.int64)])
        self.spread = np.concatenate([self.spread, np.zeros((n, 2))])
        self.tri.extend(n)

    def keep(self, mask: np.ndarray) -> None:
        self.depth, self.vel, self.anchor = self.depth[mask], self.vel[mask], self.anchor[mask]
        self.last_uv, self.last_frame = self.last_uv[mask], self.last_frame[mask]
        self.spread = self.spread[mask]
        self.tri.keep(mask)

    def fold(self, keep: np.ndarray, gone: np.ndarray, pose: Poses | None) -> None:
        """Tracks ``gone`` are the same apples as tracks ``keep`` (index arrays of equal length): each kept
        track takes the other's rays into its triangulation (re-solved, and its depth with it, when the
        union spans the minimum parallax and a pose is given), and its last detection when that is the
        more recent. The folded tracks stay in the arrays until :meth:`keep` drops them."""
        keep, gone = np.asarray(keep, np.int64), np.asarray(gone, np.int64)
        if not len(keep):
            return
        newer = self.last_frame[gone] > self.last_frame[keep]
        k, g = keep[newer], gone[newer]
        self.vel[k], self.anchor[k], self.spread[k] = self.vel[g], self.anchor[g], self.spread[g]
        self.last_uv[k], self.last_frame[k] = self.last_uv[g], self.last_frame[g]
        self.tri.fold(keep, gone)
        if pose is None or self.cfg.mode != "poses":
            return
        X, ok = self.tri.points(self.cfg.min_parallax_deg, keep)
        z = np.where(ok, pose.to_camera(np.nan_to_num(X), 0)[:, 2], np.nan)
        good = ok & (z >= self.cfg.min_depth_m)
        self.depth[keep[good]] = np.minimum(z[good], self.cfg.max_depth_m)

    def step(self, pts: np.ndarray, pose_a: Poses | None, pose_b: Poses | None,
             dt: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points ``pts (n, k, 2)`` [px] of the previous frame (``dt`` frames ago) moved to this frame.

        Returns ``(pred (n, k, 2), informed (n,), depth_b (n,))``: ``informed`` marks tracks whose step
        carries information (a pose pair, or a known velocity); ``depth_b`` is each track's depth in
        this frame under the pose step [m] (NaN where it was not used).
        """
        n, k = pts.shape[:2]
        pred = pts.copy()
        informed = np.zeros(n, bool)
        depth_b = np.full(n, np.nan)
        if n == 0 or self.cfg.mode == "none":
            return pred, informed, depth_b
        if self.cfg.mode == "poses" and pose_a is not None and pose_b is not None:
            X = pose_a.to_world(pixel_rays(self.K, pts.reshape(-1, 2)) * np.repeat(self.depth, k)[:, None], 0)
            uv, z = pose_b.project(self.K, X, 0)
            uv = uv.reshape(n, k, 2)
            ok = np.isfinite(uv).all(axis=(1, 2))
            pred[ok] = uv[ok]
            informed[ok] = True
            depth_b[ok] = z.reshape(n, k)[ok, 0]
            return pred, informed, depth_b
        known = np.isfinite(self.vel).all(1)
        pred[known] += self.vel[known, None, :] * dt
        informed[known] = True
        return pred, informed, depth_b

    def triangulated(self) -> np.ndarray:
        """``(n,)``: the track's depth comes from its own rays (they span the minimum parallax)."""
        return self.tri.cos_parallax <= np.cos(np.radians(self.cfg.min_parallax_deg))

    def step_spread(self, pose_a: Poses | None, pose_b: Poses | None) -> np.ndarray:
        """Where each anchor's uncertainty end (``anchor + spread`` of the previous frame) moves [px]:
        stepped like the anchor but at the depth ``(1 + e)`` times the track's, ``e`` the relative depth
        error allowed for (``coast_depth_error``, the untriangulated value until the rays span the
        minimum parallax). NaN where the step carries no pose information."""
        n = len(self.depth)
        if n == 0 or self.cfg.mode != "poses" or pose_a is None or pose_b is None:
            return np.full((n, 2), np.nan)
        e = np.where(self.triangulated(), self.cfg.coast_depth_error[0], self.cfg.coast_depth_error[1])
        X = pose_a.to_world(pixel_rays(self.K, self.anchor + self.spread) * (self.depth * (1.0 + e))[:, None], 0)
        uv, _ = pose_b.project(self.K, X, 0)
        return uv

    def advance(self, depth_b: np.ndarray, anchor: np.ndarray, spread_end: np.ndarray | None = None) -> None:
        """Take this frame's stepped depths (NaN keeps the old value), anchors ``(n, 2)`` [px] and the
        anchors' uncertainty ends (``anchor + spread``; NaN or None: no spread)."""
        upd = np.isfinite(depth_b)
        self.depth[upd] = depth_b[upd]
        self.anchor = np.asarray(anchor, np.float64).copy()
        if spread_end is None:
            self.spread = np.zeros_like(self.anchor)
        else:
            sp = np.asarray(spread_end, np.float64) - self.anchor
            self.spread = np.where(np.isfinite(sp), sp, 0.0)

    def detected(self, idx: np.ndarray, uv: np.ndarray, frame_id: int, pose: Poses | None) -> None:
        """Tracks ``idx`` were refreshed by detections centred at ``uv (m, 2)`` [px] in this frame.

        The anchor moves to the detection; the velocity is measured from the previous detection; with
        a pose the ray joins the triangulation, and a track whose rays span the minimum parallax takes
        the triangulated depth (clamped to the maximum depth; ignored when closer than the minimum).
        """
        idx = np.asarray(idx, np.int64)
        if len(idx) == 0:
            return
        uv = np.asarray(uv, np.float64).reshape(-1, 2)
        known = np.isfinite(self.last_uv[idx]).all(1) & (self.last_frame[idx] < frame_id)
        if known.any():
            k = idx[known]
            self.vel[k] = (uv[known] - self.last_uv[k]) / (frame_id - self.last_frame[k])[:, None]
        self.last_uv[idx] = uv
        self.last_frame[idx] = frame_id
        self.anchor[idx] = uv
        self.spread[idx] = 0.0
        if pose is None or self.cfg.mode != "poses":
            return
        self.tri.observe(idx, pose.centre[0], world_rays(self.K, uv, pose.R_wc[0]))
        X, ok = self.tri.points(self.cfg.min_parallax_deg, idx)
        z = np.where(ok, pose.to_camera(np.nan_to_num(X), 0)[:, 2], np.nan)
        # a triangulation in front of the minimum depth (noisy rays, a moving apple) is not trusted
        good = ok & (z >= self.cfg.min_depth_m)
        self.depth[idx[good]] = np.minimum(z[good], self.cfg.max_depth_m)
