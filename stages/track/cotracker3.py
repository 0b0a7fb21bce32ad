"""Tracker ``cotracker3`` (optional plug-in): CoTracker3 online from a local checkpoint, the paper's tracker.

CoTracker3's weights are CC-BY-NC, so this is never a default and nothing is
downloaded: ``track.cotracker3.checkpoint`` must name a local ``scaled_online.pth``
and the ``cotracker`` package (github.com/facebookresearch/co-tracker) must be
installed. The partition's frames are kept at the model's 384x512 resolution;
queries are the centres of the detections (score >= the query score) of every
query-interval frame; the online predictor runs over the partition in steps of
half its window (thresholding visibility x confidence at 0.6 itself). A query
within the duplicate radius of an earlier query's visible point at its frame is
dropped; detections are then matched to the visible points each frame to give
boxes, and a point invisible for longer than ``max_lost_frames`` ends its track.
"""

from __future__ import annotations

import importlib
import logging
from pathlib import Path
from typing import ClassVar

import numpy as np

from schemas.errors import ConfigError, StageError
from schemas.types import Intrinsics
from stages.track.assign import assign, pairwise_distance
from stages.track.base import FrameInput, ImageRequest
from stages.track.boxes import centres, from_centre, sizes
from stages.track.config import CoTracker3Config, PointsConfig
from stages.track.rows import RowBuffer, TrackRows

log = logging.getLogger(__name__)
MODEL_HW = (384, 512)  # CoTracker3's working resolution (height, width)


def check_available(config: CoTracker3Config) -> Path:
    """The checkpoint path, once it and the ``cotracker`` package are known to exist; ConfigError otherwise."""
    if not config.checkpoint:
        raise ConfigError("tracker 'cotracker3' needs track.cotracker3.checkpoint: the path of a local CoTracker3 "
                          "online checkpoint (scaled_online.pth; CC-BY-NC weights, never downloaded). Set it, or "
                          "use track.tracker: points (the licence-clean default)")
    path = Path(config.checkpoint).expanduser()
    if not path.is_file():
        raise ConfigError(f"track.cotracker3.checkpoint: no file at {str(path)!r}; give the path of a local "
                          "CoTracker3 online checkpoint (scaled_online.pth)")
    try:
        importlib.import_module("cotracker.predictor")
    except ImportError as exc:
        raise ConfigError(f"track.cotracker3.checkpoint is set ({str(path)!r}) but the cotracker package cannot be "
                          f"imported ({exc}); install it from github.com/facebookresearch/co-tracker, or use "
                          "track.tracker: points") from None
    return path


def load_predictor(config: CoTracker3Config):
    """The CoTracker3 online predictor built from the configured local checkpoint."""
    path = check_available(config)
    import torch
    from cotracker.predictor import CoTrackerOnlinePredictor

    log.info("cotracker3: loading %s on %s", path, config.device)
    model = CoTrackerOnlinePredictor(checkpoint=str(path), window_len=config.window_len)
    return model.to(torch.device(config.device))


class CoTracker3Tracker:
    """Collects a partition's frames and detections, runs CoTracker3 online over them in :meth:`rows`."""

    needs_images: ClassVar[bool] = True
    image_request: ClassVar[ImageRequest] = ImageRequest()

    def __init__(self, config: CoTracker3Config, points: PointsConfig, K: Intrinsics, px_scale: float = 1.0,
                 predictor=None):
        """``px_scale``: factor from the configured (reference-width) pixel radii to this camera's pixels;
        ``predictor``: an already built online predictor (else loaded from the checkpoint)."""
        self.cfg = config
        self.pcfg = points
        self.K = K
        self.duplicate_radius = points.duplicate_radius_px * px_scale
        self.match_radius = points.match_radius_px * px_scale
        self.model = predictor if predictor is not None else load_predictor(config)
        self.frames: list[np.ndarray] = []
        self.frame_ids: list[int] = []
        self.boxes: list[np.ndarray] = []
        self.scores: list[np.ndarray] = []
        self.scale = np.array([(MODEL_HW[1] - 1) / (K.width - 1), (MODEL_HW[0] - 1) / (K.height - 1)])

    def step(self, frame: FrameInput) -> None:
        import cv2

        if frame.image is None:
            # CoTracker needs every frame: an undecodable one is replaced by its predecessor (or black)
            img = self.frames[-1] if self.frames else np.zeros(MODEL_HW + (3,), np.uint8)
        else:
            img = cv2.cvtColor(cv2.resize(frame.image, MODEL_HW[::-1], interpolation=cv2.INTER_AREA),
                               cv2.COLOR_BGR2RGB)
        self.frames.append(img)
        self.frame_ids.append(frame.frame_id)
        self.boxes.append(np.asarray(frame.boxes, np.float64).reshape(-1, 4))
        self.scores.append(np.asarray(frame.scores, np.float64).reshape(-1))

    def _queries(self) -> np.ndarray:
        """``(q, 3)`` rows ``(t, x, y)``: detection centres of the query frames, in full-resolution pixels."""
        rows = []
        for t, (fid, b, s) in enumerate(zip(self.frame_ids, self.boxes, self.scores)):
            if t == 0 or fid % self.pcfg.query_interval_frames == 0:
                c = centres(b[s >= self.pcfg.min_query_score])
                rows.append(np.column_stack([np.full(len(c), t), c]))
        return np.vstack(rows) if rows else np.zeros((0, 3))

    def _run(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracks ``(T, q, 2)`` in full-resolution pixels and visibility ``(T, q)`` from the online predictor."""
        import torch

        T = len(self.frames)
        step = int(self.model.step)
        dev = torch.device(self.cfg.device)
        video = torch.from_numpy(np.stack(self.frames)).permute(0, 3, 1, 2).float()
        q = queries.copy()
        q[:, 1:] *= self.scale
        qt = torch.from_numpy(q).float()[None].to(dev)

        def chunk(a: int, b: int):
            return video[max(0, a):b][None].to(dev)

        # the predictor's online protocol: register the queries, feed windows of two steps every step,
        # then the remainder; each call returns the tracks of every frame seen so far
        self.model(video_chunk=chunk(0, min(T, 2 * step)), is_first_step=True, queries=qt)
        for i in range(2 * step, T, step):
            self.model(video_chunk=chunk(i - 2 * step, i))
        tracks, vis = self.model(video_chunk=chunk(T - ((T - 1) % step) - step - 1, T))
        if tracks is None or tracks.shape[1] < T:
            got = None if tracks is None else tracks.shape[1]
            raise StageError(f"cotracker3: the online predictor returned {got} frames of tracks for {T} frames")
        tr = tracks[0, :T].detach().cpu().numpy().astype(np.float64) / self.scale
        vi = vis[0, :T].detach().cpu().numpy().reshape(T, -1).astype(bool)
        return tr, vi

    def rows(self) -> TrackRows:
        buf = RowBuffer()
        T = len(self.frames)
        queries = self._queries()
        if T == 0 or not len(queries):
            return buf.rows()
        tr, vi = self._run(queries)
        qt = queries[:, 0].astype(np.int64)
        keep = self._suppress_duplicates(queries, qt, tr, vi)
        tr, vi, qt = tr[:, keep], vi[:, keep], qt[keep]
        n = len(qt)
        size = np.full((n, 2), np.nan)
        lost = np.zeros(n, np.int64)
        alive = np.ones(n, bool)
        for t in range(T):
            started = (qt <= t) & alive
            vis_t = vi[t] & started
            uv = tr[t]
            live = np.flatnonzero(vis_t)
            b, s = self.boxes[t], self.scores[t]
            pairs, _, _ = assign(pairwise_distance(uv[live], centres(b)), self.match_radius)
            det = np.zeros(n, bool)
            score = np.full(n, np.nan)
            box = np.full((n, 4), np.nan)
            if len(pairs):
                ti, di = live[pairs[:, 0]], pairs[:, 1]
                det[ti] = True
                score[ti] = s[di]
                size[ti] = sizes(b[di])
                box[ti] = b[di]
            first = started & np.isnan(size[:, 0])
            size[first] = np.median(sizes(b), axis=0) if len(b) else 2 * self.duplicate_radius
            lost = np.where(vis_t, 0, lost + 1)
            alive &= lost <= self.pcfg.max_lost_frames
            out = np.flatnonzero(started & alive)
            nb = from_centre(uv[out], size[out])
            nb[det[out]] = box[out][det[out]]
            buf.add(self.frame_ids[t], out, uv[out], nb, vis_t[out], det[out], score[out])
        return buf.rows()

    def _suppress_duplicates(self, queries, qt, tr, vi) -> np.ndarray:
        """Drop each query within the duplicate radius of an earlier kept query's visible point at its frame."""
        keep = np.zeros(len(qt), bool)
        for t in np.unique(qt):
            now = np.flatnonzero(qt == t)
            r = self.duplicate_radius
            older = np.flatnonzero(keep & (qt < t))
            older = older[vi[t, older]]
            if len(older):
                now = now[pairwise_distance(queries[now, 1:], tr[t, older]).min(axis=1) > r]
            d = pairwise_distance(queries[now, 1:], queries[now, 1:])
            ok = np.ones(len(now), bool)
            for j in range(len(now)):
                if ok[j]:
                    ok[j + 1:] &= d[j, j + 1:] > r
            keep[now[ok]] = True
        return keep
