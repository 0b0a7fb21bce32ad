"""Tracker ``points``: online point tracking with pyramidal Lucas-Kanade, the paper's CoTracker3 protocol.

Each track follows its centre and four points inside its box through the flow
of the grey image (``cv2.calcOpticalFlowPyrLK``), seeded by the motion prior's
step prediction. A point's visibility score is ``exp(-e^2 / (2 sigma^2))`` of its
forward-backward error ``e`` (0 when the flow fails or leaves the image); a track
is visible when the mean over its points reaches the visibility threshold and its
flow centre stays within the prior's gate of where its apple is expected.
Detections refresh boxes: each frame they are matched one-to-one to track centres
(followed or expected) within the match radius, the most recently detected tracks
first (a matching cascade). A track that coasts on its expected position is
uncertain along the image motion by what an error of its depth adds up to since
its last detection, and the match radius is measured from that segment. Every
query interval, unmatched detections above the query score that are not within
the duplicate radius of a live track start new tracks; between queries, so does a
detection that lies far from every live track's expected position. Tracks that are not seen
coast on the expected position until a detection picks them up again or they stay
lost too long. Two tracks that stay within the duplicate radius of each other
while the camera moves far enough to part two distinct apples are one apple: the
younger is folded into the older (:mod:`stages.track.duplicates`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from schemas.types import Intrinsics
from stages.common.boxes import paired_iou
from stages.common.images import JPEG_REDUCTIONS
from stages.track.assign import assign, cascade_assign, pairwise_distance, segment_distance
from stages.track.base import FrameInput, ImageRequest
from stages.track.boxes import centres, from_centre, sizes
from stages.track.config import MotionPriorConfig, PointsConfig
from stages.track.duplicates import DuplicateWatch, fold_merged
from stages.track.point_phases import Detected, Followed, FrameDetections, Matches, Prediction, Refreshed
from stages.track.prior import MotionPrior, frame_consensus
from stages.track.rows import RowBuffer, TrackRows


class PointTracker:
    """Lucas-Kanade point tracker with periodic detection queries (see the module docstring)."""

    needs_images: ClassVar[bool] = True

    def __init__(self, config: PointsConfig, prior: MotionPriorConfig, K: Intrinsics, px_scale: float = 1.0):
        """``px_scale``: factor from the configured (reference-width) pixel radii to this camera's pixels."""
        import cv2

        self.cv2 = cv2
        self.cfg = config
        self.K = K
        o = config.point_offset
        # centre, then the four diagonal points, in units of the box half-size
        self.duplicate_radius = config.duplicate_radius_px * px_scale
        self.match_radius = config.match_radius_px * px_scale
        self.isolated_radius = config.isolated_birth_px * px_scale
        self.gate = prior.gate_px * px_scale
        self.pattern = np.array([[0, 0], [-o, -o], [o, -o], [-o, o], [o, o]], np.float64)
        self.prior = MotionPrior(prior, K)
        # the largest JPEG reduction that still leaves the tracking width: the decode is the grey image itself
        self.image_request = ImageRequest(max(r for r in JPEG_REDUCTIONS
                                              if r == 1 or -(-K.width // r) >= config.tracking_width_px), grey=True)
        self.ids = np.zeros(0, np.int64)
        self.centre = np.zeros((0, 2))
        self.size = np.zeros((0, 2))
        self.pts = np.zeros((0, len(self.pattern), 2))
        self.visible = np.zeros(0, bool)
        self.lost = np.zeros(0, np.int64)
        self.undetected = np.zeros(0, np.int64)
        self.next_id = 0
        self.prev_grey: np.ndarray | None = None
        self.prev_scale = (1.0, 1.0)
        self.prev_frame: int | None = None
        self.prev_pose = None
        self.buf = RowBuffer()
        self.watch = DuplicateWatch(self.duplicate_radius, K.fx, config.fold_separation_m)
        self.merged: dict[int, int] = {}
        """younger track id -> the older id it was folded into (its rows are relabelled in :meth:`rows`)"""
        # counts: points followed by flow, track flows rejected by the prior's gate, duplicate tracks folded
        self.stats = {"flow_points": 0, "flow_rejected_by_prior": 0, "duplicates_folded": 0}

    # ------------------------------------------------------------------ helpers
    def _pattern(self, centre: np.ndarray, size: np.ndarray) -> np.ndarray:
        return centre[:, None, :] + self.pattern[None, :, :] * (0.5 * size[:, None, :])

    def _grey(self, image: np.ndarray, frame_size: tuple[int, int] | None) -> tuple[np.ndarray, tuple[float, float]]:
        """The grey tracking image (at most ``tracking_width_px`` wide) and its x/y scale from the frame's
        ``frame_size`` (None: the image is the frame at full resolution)."""
        cv2 = self.cv2
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        h, w = grey.shape
        fw, fh = frame_size or (w, h)
        s = self.cfg.tracking_width_px / w
        if s < 1.0:
            grey = cv2.resize(grey, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
        return grey, (grey.shape[1] / fw, grey.shape[0] / fh)

    @staticmethod
    def _to_scaled(p: np.ndarray, scale: tuple[float, float]) -> np.ndarray:
        # pixel centres: full-resolution x maps to (x + 0.5) * s - 0.5 on the resized image
        return (p + 0.5) * np.asarray(scale) - 0.5

    @staticmethod
    def _from_scaled(p: np.ndarray, scale: tuple[float, float]) -> np.ndarray:
        return (p + 0.5) / np.asarray(scale) - 0.5

    def _flow(self, grey: np.ndarray, scale: tuple[float, float], pts: np.ndarray, guess: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Forward-backward LK of ``pts (n, k, 2)`` seeded at ``guess``; returns new points and point scores."""
        cv2 = self.cv2
        n, k = pts.shape[:2]
        p0 = self._to_scaled(pts.reshape(-1, 2), self.prev_scale).astype(np.float32).reshape(-1, 1, 2)
        g = self._to_scaled(guess.reshape(-1, 2), scale).astype(np.float32).reshape(-1, 1, 2)
        win = (self.cfg.lk_window_px, self.cfg.lk_window_px)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, self.cfg.lk_iterations, 0.01)
        lk = dict(winSize=win, maxLevel=self.cfg.lk_levels, criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(self.prev_grey, grey, p0, g.copy(), **lk)
        pb, st2, _ = cv2.calcOpticalFlowPyrLK(grey, self.prev_grey, p1, p0.copy(), **lk)
        fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
        score = np.exp(-0.5 * (fb / self.cfg.fb_sigma_px) ** 2) * (st1.ravel() == 1) * (st2.ravel() == 1)
        new = self._from_scaled(p1.reshape(-1, 2).astype(np.float64), scale).reshape(n, k, 2)
        inside = ((new[..., 0] >= 0) & (new[..., 0] <= self.K.width - 1)
                  & (new[..., 1] >= 0) & (new[..., 1] <= self.K.height - 1))
        self.stats["flow_points"] += n * k
        return new, score.reshape(n, k) * inside

    # ------------------------------------------------------------------ one frame
    def step(self, frame: FrameInput) -> None:
        """Track one frame (see the module docstring): seven phases, each reading the previous one's result."""
        grey, scale = self._grey(frame.image, frame.frame_size) if frame.image is not None else (None, None)
        pred = self._predict(frame)                                  # 1. the prior's step
        moved = self._follow(grey, scale, pred)                      # 2. the flow
        dets = _detections(frame)
        matches = self._match(dets, pred, moved)                     # 3. detections refresh boxes
        seen = self._refresh(dets, matches, moved)
        self._learn(frame, pred, moved, seen, matches)               # 4. the prior learns
        detected = self._drop_lost(seen)                             # 5. lost or gone tracks end
        detected = self._fold_duplicates(frame, detected)            # 6. duplicate tracks fold
        detected = self._query(frame, dets, matches, detected)       # 7. births
        self._emit(frame, detected, grey, scale)

    def _predict(self, frame: FrameInput) -> Prediction:
        """Phase 1: every live track's points and anchor stepped into this frame by the motion prior.

        Reads the tracks' points, the prior's anchors and the previous frame's id and pose.
        """
        dt = 1 if self.prev_frame is None else max(1, frame.frame_id - self.prev_frame)
        k = len(self.pattern)
        stepped, informed, depth = self.prior.step(
            np.concatenate([self.pts, self.prior.anchor[:, None, :]], axis=1), self.prev_pose, frame.pose, dt)
        spread_end = self.prior.step_spread(self.prev_pose, frame.pose)
        anchor = stepped[:, k]
        informed &= np.isfinite(anchor).all(axis=1)
        return Prediction(stepped[:, :k], anchor, spread_end, informed, depth)

    def _follow(self, grey: np.ndarray | None, scale, pred: Prediction) -> Followed:
        """Phase 2: the flow follows the tracks seen last frame; the others coast on their anchor (or on the
        step where it carries no information).

        Reads the tracks' state and the previous grey image; counts the flows the prior's gate rejects.
        """
        n = len(self.ids)
        anchor, spread_end = pred.anchor, pred.spread_end
        fi = np.flatnonzero(self.visible & (grey is not None) & (self.prev_grey is not None))
        if len(fi):
            new, good, vis, flow_c = self._flow_centres(grey, scale, self.pts[fi], pred.guess[fi], self.centre[fi])
            use = vis & pred.informed[fi]
            anchor, spread_end = self._consensus(pred, fi[use], flow_c[use])
            # the anchor gates the flow: a flow that strayed from it follows something else
            strayed = use & (np.linalg.norm(flow_c - anchor[fi], axis=1) > self.gate)
            self.stats["flow_rejected_by_prior"] += int(strayed.sum())
            ok = vis & ~strayed
        centre = np.where(pred.informed[:, None], anchor, pred.guess[:, 0]) if n else np.zeros((0, 2))
        pts = self._pattern(centre, self.size)
        followed = np.zeros(n, bool)
        if len(fi):
            vi = fi[ok]
            centre[vi] = flow_c[ok]
            pts[vi] = np.where(good[ok][..., None], new[ok], self._pattern(centre[vi], self.size[vi]))
            followed[vi] = True
        return Followed(anchor, spread_end, centre, pts, followed)

    def _flow_centres(self, grey: np.ndarray, scale, pts: np.ndarray, guess: np.ndarray, centre: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The flow of tracks' points ``pts (f, k, 2)`` seeded at ``guess``.

        Returns their new points ``(f, k, 2)``, which points are good ``(f, k)``, which tracks are visible
        ``(f,)`` (mean point score at least the visibility threshold) and each visible track's ``centre``
        moved by the median of its good points' displacements ``(f, 2)`` (NaN where not visible).
        """
        new, score = self._flow(grey, scale, pts, guess)
        vis = score.mean(axis=1) >= self.cfg.visibility_threshold
        good = score >= self.cfg.visibility_threshold
        flow_c = np.full((len(pts), 2), np.nan)
        # a visible track has at least one good point (its mean score reached the threshold)
        flow_c[vis] = centre[vis] + _median_of_good(new[vis] - pts[vis], good[vis])
        return new, good, vis, flow_c

    def _consensus(self, pred: Prediction, idx: np.ndarray, flow_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every anchor and segment end corrected by this frame's pose error.

        This frame's pose error (and camera vibration) moves every apple alike, or by the inverse of its
        depth: the offsets ``flow_c (u, 2)`` minus the step of the followed, informed tracks ``idx`` measure
        it. Fewer than ``min_consensus_tracks`` of them leave the prediction as it is.
        """
        pc = self.prior.cfg
        if len(idx) < pc.min_consensus_tracks:
            return pred.anchor, pred.spread_end
        off = flow_c - pred.guess[idx, 0]
        if pc.consensus == "depth":
            shift, trans = frame_consensus(off, pred.depth[idx], pc.min_consensus_tracks)
        else:
            shift, trans = np.median(off, axis=0), np.zeros(2)
        z = np.where(np.isfinite(pred.depth), pred.depth, self.prior.depth)
        return pred.anchor + shift + trans / z[:, None], pred.spread_end + shift + trans / z[:, None]

    def _match(self, dets: FrameDetections, pred: Prediction, moved: Followed) -> Matches:
        """Phase 3: detections matched one-to-one to the tracks' centres within the match radius.

        A coasting track's apple lies on a segment along the image motion (its depth is uncertain); a track
        the flow followed this frame is where the flow put it. Reads the tracks' sizes and undetected counts.
        """
        cfg = self.cfg
        n = len(self.ids)
        coasting = pred.informed & ~moved.followed
        spread = np.where(coasting[:, None], moved.spread_end - moved.anchor, 0.0) if n else np.zeros((0, 2))
        spread = np.where(np.isfinite(spread), spread, 0.0)
        cost, nearest = segment_distance(moved.centre, spread, dets.centres, self.match_radius)
        # a detection near no live track's expected position is a new apple whatever the frame
        isolated = ~(cost <= self.isolated_radius).any(axis=0) if n else np.ones(len(dets.centres), bool)
        if cfg.match_min_iou > 0:
            # a neighbouring apple's box overlaps a track's box far less than the apple's own box does (the
            # track's box at its most plausible place on the segment)
            m = len(dets.centres)
            tb = from_centre(nearest.reshape(-1, 2), np.repeat(self.size, m, axis=0))
            cost[paired_iou(tb, np.tile(dets.boxes, (n, 1))).reshape(n, m) < cfg.match_min_iou] = np.inf
        if cfg.match_cascade:
            pairs, _, unmatched = cascade_assign(cost, self.match_radius, self.undetected)
        else:
            pairs, _, unmatched = assign(cost, self.match_radius)
        return Matches(pairs, unmatched, isolated)

    def _refresh(self, dets: FrameDetections, matches: Matches, moved: Followed) -> Refreshed:
        """Phase 3 applied: a matched track takes its detection's centre and box.

        Writes the tracks' sizes and their undetected and lost counts.
        """
        cfg = self.cfg
        n = len(self.ids)
        centre, pts, visible = moved.centre.copy(), moved.pts.copy(), moved.followed.copy()
        detected = np.zeros(n, bool)
        det_score = np.full(n, np.nan)
        if len(matches.pairs):
            ti, di = matches.pairs[:, 0], matches.pairs[:, 1]
            centre[ti] = dets.centres[di]
            self.size[ti] = sizes(dets.boxes[di])
            pts[ti] = self._pattern(centre[ti], self.size[ti])
            visible[ti] = True
            detected[ti] = True
            det_score[ti] = dets.scores[di]
        self.undetected = np.where(detected, 0, self.undetected + 1)
        visible &= self.undetected <= cfg.max_undetected_frames
        self.lost = np.where(visible, 0, self.lost + 1)
        return Refreshed(centre, pts, visible, Detected(detected, det_score))

    def _learn(self, frame: FrameInput, pred: Prediction, moved: Followed, seen: Refreshed,
               matches: Matches) -> None:
        """Phase 4: the prior takes this frame's depths, anchors and segment ends, and the detections."""
        n = len(self.ids)
        informed = pred.informed[:, None]
        self.prior.advance(pred.depth, np.where(informed, moved.anchor, seen.centre) if n else np.zeros((0, 2)),
                           np.where(informed, moved.spread_end, np.nan) if n else None)
        if len(matches.pairs):
            ti = matches.pairs[:, 0]
            self.prior.detected(ti, seen.centre[ti], frame.frame_id, frame.pose)

    def _drop_lost(self, seen: Refreshed) -> Detected:
        """Phase 5: the refreshed tracks become the state; those lost too long or gone out of the image end.
        Returns the detection flags of the tracks that remain."""
        b = self.cfg.border_px
        c = seen.centre
        inside = ((c[:, 0] >= -b) & (c[:, 0] <= self.K.width - 1 + b)
                  & (c[:, 1] >= -b) & (c[:, 1] <= self.K.height - 1 + b))
        alive = (self.lost <= self.cfg.max_lost_frames) & inside
        self._set_state(alive, seen.centre, seen.pts, seen.visible)
        return seen.detected.take(alive)

    def _fold_duplicates(self, frame: FrameInput, detected: Detected) -> Detected:
        """Phase 6: two tracks that have stayed together longer than two apples could become one, the older."""
        pairs = self.watch.update(self.ids, self.centre, self.visible, self.prior.depth,
                                  _lateral_baseline(self.prev_pose, frame.pose))
        return self._fold(np.array(pairs, np.int64), detected, frame.pose) if pairs else detected

    def _query(self, frame: FrameInput, dets: FrameDetections, matches: Matches, detected: Detected) -> Detected:
        """Phase 7: new tracks from unmatched detections, every query interval; between queries only from
        detections that no live track can explain. Returns the flags with the new tracks' appended."""
        fid = frame.frame_id
        unmatched = matches.unmatched
        if not (self.prev_frame is None or fid % self.cfg.query_interval_frames == 0):
            unmatched = unmatched[matches.isolated[unmatched]] if self.isolated_radius > 0 else unmatched[:0]
        if not len(unmatched):
            return detected
        sel = self._births(dets.boxes[unmatched], dets.scores[unmatched])
        if not len(sel):
            return detected
        new = np.arange(len(self.ids) - len(sel), len(self.ids))
        self.prior.detected(new, self.centre[new], fid, frame.pose)
        return detected.extended(dets.scores[unmatched][sel])

    def _emit(self, frame: FrameInput, detected: Detected, grey: np.ndarray | None, scale) -> None:
        """The frame's rows, and what the next frame flows from."""
        self.buf.add(frame.frame_id, self.ids, self.centre, from_centre(self.centre, self.size), self.visible,
                     detected.mask, detected.score)
        if grey is not None:
            self.prev_grey, self.prev_scale = grey, scale
        else:
            # no image: nothing to flow from next frame; every track coasts until a detection
            self.prev_grey = None
            self.visible = np.zeros(len(self.ids), bool)
        self.prev_frame, self.prev_pose = frame.frame_id, frame.pose

    def _set_state(self, alive, centre, pts, visible) -> None:
        self.ids, self.centre, self.size = self.ids[alive], centre[alive], self.size[alive]
        self.pts, self.visible = pts[alive], visible[alive]
        self.lost, self.undetected = self.lost[alive], self.undetected[alive]
        self.prior.keep(alive)

    def _fold(self, pairs: np.ndarray, detected: Detected, pose) -> Detected:
        """Fold track ``pairs[:, 1]`` into track ``pairs[:, 0]`` (indices, disjoint); returns the frame's
        detection flags of the remaining tracks. The survivor keeps its identity and takes
        the other's box when only the other was refreshed by a detection this frame."""
        keep, gone = pairs[:, 0], pairs[:, 1]
        mask, score = detected.mask.copy(), detected.score.copy()
        take = mask[gone] & ~mask[keep]
        k, g = keep[take], gone[take]
        self.centre[k], self.size[k], self.pts[k] = self.centre[g], self.size[g], self.pts[g]
        mask[k], score[k] = True, score[g]
        self.visible[keep] |= self.visible[gone]
        self.lost[keep] = np.minimum(self.lost[keep], self.lost[gone])
        self.undetected[keep] = np.minimum(self.undetected[keep], self.undetected[gone])
        self.prior.fold(keep, gone, pose)
        for y, o in zip(self.ids[gone].tolist(), self.ids[keep].tolist()):
            self.merged[y] = o
        self.stats["duplicates_folded"] += len(gone)
        alive = np.ones(len(self.ids), bool)
        alive[gone] = False
        self._set_state(alive, self.centre, self.pts, self.visible)
        return Detected(mask, score).take(alive)

    def _births(self, boxes: np.ndarray, scores: np.ndarray) -> np.ndarray:
        """Start tracks from the query detections that duplicate no live track; returns their indices."""
        cfg = self.cfg
        r = self.duplicate_radius
        cand = np.flatnonzero(scores >= cfg.min_query_score)
        if len(cand) and len(self.centre):
            near = pairwise_distance(centres(boxes[cand]), self.centre).min(axis=1) <= r
            cand = cand[~near]
        cand = cand[np.argsort(-scores[cand], kind="stable")]
        c = centres(boxes[cand])
        # greedy by score among the candidates themselves (a handful per query frame)
        keep = np.ones(len(cand), bool)
        d = pairwise_distance(c, c)
        for j in range(len(cand)):
            if keep[j]:
                keep[j + 1:] &= d[j, j + 1:] > r
        sel = cand[keep]
        m = len(sel)
        if m == 0:
            return sel
        new_c, new_s = centres(boxes[sel]), sizes(boxes[sel])
        self.ids = np.concatenate([self.ids, np.arange(self.next_id, self.next_id + m)])
        self.next_id += m
        self.centre = np.vstack([self.centre, new_c])
        self.size = np.vstack([self.size, new_s])
        self.pts = np.concatenate([self.pts, self._pattern(new_c, new_s)])
        self.visible = np.concatenate([self.visible, np.ones(m, bool)])
        self.lost = np.concatenate([self.lost, np.zeros(m, np.int64)])
        self.undetected = np.concatenate([self.undetected, np.zeros(m, np.int64)])
        self.prior.extend(m)
        return sel

    def rows(self) -> TrackRows:
        """Every emitted row, folded duplicates relabelled to the track they joined."""
        return fold_merged(self.buf.rows(), self.merged)


def _detections(frame: FrameInput) -> FrameDetections:
    """The frame's detection boxes and scores as float arrays, and the boxes' centres."""
    boxes = np.asarray(frame.boxes, np.float64).reshape(-1, 4)
    return FrameDetections(boxes, np.asarray(frame.scores, np.float64).reshape(-1), centres(boxes))


def _lateral_baseline(pose_a, pose_b) -> float:
    """Camera translation across the optical axis of ``pose_b`` between two frames (one-row poses) [m] (0 without
    both)."""
    if pose_a is None or pose_b is None:
        return 0.0
    d = (pose_b.centre[0] - pose_a.centre[0]) @ pose_b.R_wc[0]
    return float(np.hypot(d[0], d[1]))


def _median_of_good(disp: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Per track, the median ``(n, 2)`` of the displacements ``disp (n, k, 2)`` of its good points.

    Every row has at least one good point (a visible track's mean score reached the threshold, so
    some point did). Bad points sort last as +inf; the median sits at ranks (c - 1) // 2 and c // 2.
    """
    s = np.sort(np.where(good[..., None], disp, np.inf), axis=1)
    c = good.sum(axis=1)
    rows = np.arange(len(disp))
    lo, hi = s[rows, (c - 1) // 2], s[rows, c // 2]
    return 0.5 * (lo + hi)
