"""Tracking in overlapping time windows (one Dask task each) and stitching their identities.

Window ``k`` owns the frames ``[start, stop)`` and starts tracking ``overlap``
frames earlier, at ``begin``. Its identities are tied to window ``k - 1``'s by the
overlap ``[begin, start)``, which both tracked: two tracks are one apple when
their visible centres lie within the duplicate radius in at least ``min_shared``
overlap frames (one-to-one, most shared frames first). A window keeps only the
rows of the frames it owns, so every frame's rows come from exactly one window.

Why windows rather than one sequential pass: the ``points`` tracker's cost is
mostly decoding and flowing the frames, which windows spread over Dask workers,
while a 30-frame overlap (three query intervals) lets every apple in view at a
boundary be re-queried and followed by both windows before the later one owns
it. Measured with ``bench/track.py`` on the twin: the demo preset (2286 frames,
four 600-frame windows) scores the same HOTA/AssA/#IDs stitched as in one window,
and the 1280x720 30 fps twin (901 frames, two windows) loses 0.1 HOTA point; the
overlap costs 5 % more frames decoded.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from schemas.table import TableRef
from schemas.types import Intrinsics
from stages.common.images import decode_frame
from stages.common.poses import Poses
from stages.track.assign import assign, pairwise_distance
from stages.track.base import FrameInput, ImageRequest
from stages.track.config import TrackConfig
from stages.track.registry import TRACKERS
from stages.track.rows import TrackRows

log = logging.getLogger(__name__)
_IMAGE_COLUMNS = ("frame_id", "encoding", "width_px", "height_px", "image", "path")


@dataclass(frozen=True)
class Window:
    """Frame-id bounds of one partition: tracks ``[begin, stop)``, owns ``[start, stop)``."""

    index: int
    begin: int
    start: int
    stop: int


def plan_windows(frame_ids: np.ndarray, size: int, overlap: int) -> list[Window]:
    """Windows over the sorted ``frame_ids``, as many as it takes windows of ``size`` frames to cover them (0: one
    window), each starting ``overlap`` frames earlier (so each tracks at most ``size + overlap`` frames, give or
    take the rounding).

    Parallel tasks should take equal time, so every window tracks the same number of frames: each after the
    first also tracks the ``overlap`` frames before its own, so the first owns ``overlap`` frames more and
    each later boundary moves ``overlap * (count - k) / count`` frames past the equal split (on the 901-frame
    1280x720 twin: windows of 466 and 435 + 30 frames, not 450 and 451 + 30). With an overlap as long as
    the windows themselves the split stays equal."""
    n = len(frame_ids)
    if n == 0:
        return []
    count = 1 if size <= 0 else -(-n // size)
    shift = overlap if overlap < n / count else 0
    bounds = [0] + [round(k * n / count + shift * (count - k) / count) for k in range(1, count)] + [n]
    out = []
    for k, (s, e) in enumerate(zip(bounds[:-1], bounds[1:])):
        stop = int(frame_ids[e]) if e < n else int(frame_ids[-1]) + 1
        out.append(Window(k, int(frame_ids[max(0, s - overlap)]), int(frame_ids[s]), stop))
    return out


@dataclass(frozen=True)
class WindowTask:
    """Everything one partition needs (picklable): frames to read, detections, poses, intrinsics, config."""

    window: Window
    frame_ids: np.ndarray
    """every frame id in ``[begin, stop)``, ascending"""
    det_frame: np.ndarray
    det_boxes: np.ndarray
    det_scores: np.ndarray
    poses: Poses
    K: Intrinsics
    config: TrackConfig
    frames: TableRef | None = None
    """the frames artifact, for trackers that need images"""
    row_groups: tuple[int, ...] = ()
    """row groups of ``frames`` holding ``[begin, stop)``"""


@dataclass(frozen=True)
class WindowResult:
    """A partition's rows (local track ids, all frames it tracked) and its counts and timings."""

    window: Window
    rows: TrackRows
    stats: dict = field(default_factory=dict)


def run_window(task: WindowTask) -> WindowResult:
    """Track one window (module-level, so a Dask worker can run it)."""
    entry = TRACKERS.lookup(task.config.tracker)
    tracker = entry.build(task.config, task.K)
    t0 = time.perf_counter()
    images = _read_images(task) if entry.needs_images else {}
    t_read = time.perf_counter() - t0
    decode_s = 0.0
    undecodable: list[int] = []
    order = np.argsort(task.det_frame, kind="stable")
    dfid, dbox, dsc = task.det_frame[order], task.det_boxes[order], task.det_scores[order]
    lo = np.searchsorted(dfid, task.frame_ids, side="left")
    hi = np.searchsorted(dfid, task.frame_ids, side="right")
    pose_row, has_pose = task.poses.rows(task.frame_ids)
    t1 = time.perf_counter()
    for k, (fid, a, b) in enumerate(zip(task.frame_ids.tolist(), lo, hi)):
        image, size = None, None
        if entry.needs_images:
            td = time.perf_counter()
            image, size = _decode(images.get(fid), tracker.image_request)
            decode_s += time.perf_counter() - td
            if image is None:
                undecodable.append(fid)
        pose = task.poses.take(pose_row[k:k + 1]) if has_pose[k] else None
        tracker.step(FrameInput(fid, dbox[a:b], dsc[a:b], pose, image, size))
    rows = tracker.rows()
    total = time.perf_counter() - t1
    stats = {"frames": int(len(task.frame_ids)), "undecodable": undecodable, "read_s": t_read,
             "decode_s": decode_s, "track_s": total - decode_s, **getattr(tracker, "stats", {})}
    return WindowResult(task.window, rows, stats)


def _decode(rec: tuple | None, request: ImageRequest) -> tuple[np.ndarray | None, tuple[int, int] | None]:
    """A frame record ``(encoding, width, height, image, path)`` decoded as the tracker asks, and the frame's
    ``(width, height)`` [px]: the record's for a reduced decode (ingest reads it from the image header),
    else the image's own (a record without a size, ``0 x 0``, is decoded in full)."""
    if rec is None:
        return None, None
    w, h = rec[1], rec[2]
    r = request.reduction if w > 0 and h > 0 else 1
    image = decode_frame(*rec, reduction=r, grey=request.grey)
    return image, ((int(w), int(h)) if image is not None and r > 1 else None)


def _read_images(task: WindowTask) -> dict[int, tuple]:
    """``frame_id -> (encoding, width, height, image bytes, path)`` of the window's frames."""
    if task.frames is None or not task.row_groups:
        return {}
    t = task.frames.read(columns=list(_IMAGE_COLUMNS), row_groups=list(task.row_groups))
    fid = t.column("frame_id").to_numpy()
    sel = np.flatnonzero((fid >= task.window.begin) & (fid < task.window.stop))
    cols = {c: t.column(c).to_pylist() for c in _IMAGE_COLUMNS[1:]}
    return {int(fid[i]): (cols["encoding"][i], cols["width_px"][i], cols["height_px"][i], cols["image"][i],
                          cols["path"][i]) for i in sel}


def stitch(results: list[WindowResult], radius_px: float, min_shared: int) -> tuple[TrackRows, dict]:
    """Join the windows' rows under run-wide track ids (0, 1, ...); returns rows and stitch counts.

    Counts: ``{"boundaries", "joined", "started_at_boundary"}`` — tracks continued across a window
    boundary, and tracks of a later window that matched none of the earlier window's.
    """
    results = sorted(results, key=lambda r: r.window.index)
    parts: list[TrackRows] = []
    counts = {"boundaries": max(0, len(results) - 1), "joined": 0, "started_at_boundary": 0}
    next_gid = 0
    prev: WindowResult | None = None
    prev_map: dict[int, int] = {}
    for res in results:
        w, rows = res.window, res.rows
        gmap: dict[int, int] = {}
        owned = rows.take((rows.frame_id >= w.start) & (rows.frame_id < w.stop))
        if prev is not None and len(rows):
            overlap = (rows.frame_id >= w.begin) & (rows.frame_id < w.start)
            p_rows = prev.rows
            p_overlap = (p_rows.frame_id >= w.begin) & (p_rows.frame_id < w.start)
            for a, b in _match_overlap(p_rows.take(p_overlap), rows.take(overlap), radius_px, min_shared):
                gmap[b] = prev_map[a]
            counts["joined"] += len(gmap)
            # tracks seen in the overlap that found no partner: a possible identity break at the boundary
            seen = set(rows.track_id[overlap & rows.visible].tolist()) & set(owned.track_id.tolist())
            counts["started_at_boundary"] += len(seen - set(gmap))
        for lid in np.unique(rows.track_id).tolist():
            if lid not in gmap:
                gmap[lid] = next_gid
                next_gid += 1
        if len(owned):
            parts.append(owned.with_ids(np.array([gmap[i] for i in owned.track_id.tolist()], np.int64)))
        prev, prev_map = res, gmap
    return TrackRows.concat(parts), counts


def _match_overlap(a: TrackRows, b: TrackRows, radius_px: float, min_shared: int) -> list[tuple[int, int]]:
    """Pairs ``(track of a, track of b)`` sharing the most overlap frames with centres within the radius."""
    va, vb = a.take(a.visible), b.take(b.visible)
    if not len(va) or not len(vb):
        return []
    ia, ta = np.unique(va.track_id, return_inverse=True)
    ib, tb = np.unique(vb.track_id, return_inverse=True)
    shared = np.zeros((len(ia), len(ib)))
    for f in np.intersect1d(va.frame_id, vb.frame_id):
        ra, rb = np.flatnonzero(va.frame_id == f), np.flatnonzero(vb.frame_id == f)
        close = pairwise_distance(va.uv[ra], vb.uv[rb]) <= radius_px
        i, j = np.nonzero(close)
        np.add.at(shared, (ta[ra[i]], tb[rb[j]]), 1.0)
    pairs, _, _ = assign(-shared, -float(min_shared))
    return [(int(ia[p]), int(ib[q])) for p, q in pairs]
