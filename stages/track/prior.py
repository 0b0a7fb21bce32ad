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
(the median offset between the flow and the step over the tracks it follows):
the fused poses' frame-to-frame error and the camera's own vibration move all
apples alike, and the consensus measures exactly that.

Only detection-refreshed observations update the anchor, the triangulation and
the velocity, so flow drift never leaks into them.
"""

from __future__ import annotations

import numpy as np

from schemas.types import Intrinsics
from stages.track.config import MotionPriorConfig
from stages.track.motion import CameraPose, RayTriangulator, backproject, depth_of, project, world_rays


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
        self.tri.extend(n)

    def keep(self, mask: np.ndarray) -> None:
        self.depth, self.vel, self.anchor = self.depth[mask], self.vel[mask], self.anchor[mask]
        self.last_uv, self.last_frame = self.last_uv[mask], self.last_frame[mask]
        self.tri.keep(mask)

    def step(self, pts: np.ndarray, pose_a: CameraPose | None, pose_b: CameraPose | None,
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
            X = backproject(self.K, pose_a, pts.reshape(-1, 2), np.repeat(self.depth, k))
            uv, z = project(self.K, pose_b, X)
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

    def advance(self, depth_b: np.ndarray, anchor: np.ndarray) -> None:
        """Take this frame's stepped depths (NaN keeps the old value) and anchors ``(n, 2)`` [px]."""
        upd = np.isfinite(depth_b)
        self.depth[upd] = depth_b[upd]
        self.anchor = np.asarray(anchor, np.float64).copy()

    def detected(self, idx: np.ndarray, uv: np.ndarray, frame_id: int, pose: CameraPose | None) -> None:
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
        if pose is None or self.cfg.mode != "poses":
            return
        self.tri.observe(idx, pose.c, world_rays(self.K, pose, uv))
        X, ok = self.tri.points(self.cfg.min_parallax_deg)
        X, ok = X[idx], ok[idx]
        z = np.where(ok, depth_of(pose, np.nan_to_num(X)), np.nan)
        # a triangulation in front of the minimum depth (noisy rays, a moving apple) is not trusted
        good = ok & (z >= self.cfg.min_depth_m)
        self.depth[idx[good]] = np.minimum(z[good], self.cfg.max_depth_m)
