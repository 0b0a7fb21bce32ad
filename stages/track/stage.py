"""Stage track: apple detections -> identities across frames (``tracks``) and a ``track_report``.

Trackers (``track.tracker``, one module each behind :mod:`stages.track.registry`):
``points`` (default; Lucas-Kanade point tracking under the paper's CoTracker3
online protocol, with the pose-based motion prior), ``hungarian``, ``sort`` and
``bytetrack`` (box baselines), ``cotracker3`` (optional plug-in, local checkpoint).
Tracking runs in overlapping time windows, one partition each, stitched by
identity in the overlaps (:mod:`stages.track.windows`).
"""

from __future__ import annotations

import logging

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas import perception as ps
from schemas.errors import InputDataError
from schemas.table import TableRef
from schemas.types import Intrinsics
from stages.common.poses import Poses
from stages.parallel import PartitionMap, serial_map
from stages.track.config import TrackConfig, pixel_scale
from stages.track.cotracker3 import check_available
from stages.track.registry import TRACKERS
from stages.track.rows import TrackRows, trim_and_filter
from stages.track.windows import WindowTask, plan_windows, run_window, stitch

log = logging.getLogger(__name__)
FIRST_IDS = 10
"""frame ids listed per problem in the report (the count is always complete), as in detect_report"""


def track(frames: TableRef, detections: pa.Table, frame_poses: pa.Table, camera: pa.Table, *,
          config: TrackConfig, pmap: PartitionMap = serial_map) -> dict:
    """Track the run's apples.

    Inputs: ``frames`` (lazy FRAMES artifact; decoded only by trackers that use images),
    ``detections`` (DETECTIONS, pixel boxes and scores per frame), ``frame_poses``
    (FRAME_POSES, camera-to-ENU pose of the frames that have one; optical frame),
    ``camera`` (CAMERA intrinsics). Outputs: ``tracks`` (TRACKS: one row per track and
    frame from its first to its last visible frame, ids from 1, tracks visible in fewer than
    ``min_track_length`` frames dropped) and ``track_report`` (counts of frames, undecodable
    frames, frames without pose or detections, tracks kept and dropped, stitching, timings).
    """
    entry = TRACKERS.lookup(config.tracker)
    if config.tracker == "cotracker3":
        check_available(config.cotracker3)
    frame_ids = np.sort(frames.read(columns=["frame_id"]).column("frame_id").to_numpy())
    det_frame, det_boxes, det_scores = _detections(detections, frame_ids)
    poses = Poses.from_table(frame_poses)
    report: dict = _input_report(config, frame_ids, det_frame, det_scores, poses)
    if not len(frame_ids):
        # an empty recording may have no camera info either: nothing to track, nothing to fail on
        log.warning("track: the run has no frames; writing an empty tracks table")
        report.update(_empty_tracks_report())
        return {"tracks": ps.TRACKS.empty(), "track_report": report}
    K = Intrinsics.from_camera_table(camera)

    windows = plan_windows(frame_ids, config.windows.frames, config.windows.overlap_frames)
    groups = _row_group_bounds(frames) if entry.needs_images else []
    tasks = []
    for w in windows:
        in_w = (frame_ids >= w.begin) & (frame_ids < w.stop)
        dm = (det_frame >= w.begin) & (det_frame < w.stop)
        rg = tuple(i for i, (lo, hi) in enumerate(groups) if hi >= w.begin and lo < w.stop)
        tasks.append(WindowTask(w, frame_ids[in_w], det_frame[dm], det_boxes[dm], det_scores[dm],
                                poses.take((poses.frame_id >= w.begin) & (poses.frame_id < w.stop)), K, config,
                                frames if entry.needs_images else None, rg))
    log.info("track: %s tracker over %d frames in %d window(s)", config.tracker, len(frame_ids), len(windows))
    results = pmap(run_window, tasks)

    radius = config.points.duplicate_radius_px * pixel_scale(config, K.width)
    rows, stitched = stitch(results, radius, config.windows.min_shared_frames)
    rows, counts = trim_and_filter(rows, config.min_track_length)
    rows = _relabel(rows)
    table = _table(rows)
    report.update(_result_report(config, results, stitched, counts, rows, entry.needs_images, len(frame_ids)))
    log.info("track: %d tracks (%d shorter than %d frames dropped), %d rows", report["tracks"]["kept"],
             counts["tracks_short"], config.min_track_length, table.num_rows)
    return {"tracks": table, "track_report": report}


def _detections(detections: pa.Table, frame_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame ids ``(n,)``, boxes ``(n, 4)`` and scores ``(n,)`` of the detections, checked."""
    if detections.num_rows == 0:
        return np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0)
    fid = detections.column("frame_id").to_numpy().astype(np.int64)
    box = np.stack([detections.column(c).to_numpy().astype(np.float64)
                    for c in ("x1_px", "y1_px", "x2_px", "y2_px")], axis=1)
    score = detections.column("score").to_numpy().astype(np.float64)
    unknown = ~np.isin(fid, frame_ids)
    if unknown.any():
        raise InputDataError(f"detections: {int(unknown.sum())} row(s) name frame_id values absent from frames "
                             f"(first: {int(fid[unknown][0])})")
    bad = ~np.isfinite(box).all(axis=1) | (box[:, 2] < box[:, 0]) | (box[:, 3] < box[:, 1])
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputDataError(f"detections: box x1_px/y1_px/x2_px/y2_px = {box[i].tolist()} px of frame_id "
                             f"{int(fid[i])} is not finite or has x2 < x1 / y2 < y1")
    if not np.isfinite(score).all():
        raise InputDataError("detections: column score holds NaN or infinite values")
    return fid, box, score


def _row_group_bounds(frames: TableRef) -> list[tuple[int, int]]:
    """``(min, max)`` frame id of every row group of the frames artifact (a window reads only its own)."""
    meta = pq.ParquetFile(frames.path).metadata
    col = meta.schema.names.index("frame_id")
    out = []
    start = 0
    ids = None
    for i in range(meta.num_row_groups):
        st = meta.row_group(i).column(col).statistics
        if st is not None and st.has_min_max:
            out.append((int(st.min), int(st.max)))
        else:
            if ids is None:
                ids = frames.read(columns=["frame_id"]).column("frame_id").to_numpy()
            part = ids[start:start + meta.row_group(i).num_rows]
            out.append((int(part.min()), int(part.max())) if len(part) else (0, -1))
        start += meta.row_group(i).num_rows
    return out


def _relabel(rows: TrackRows) -> TrackRows:
    """Track ids 1, 2, ... in order of each track's first frame (ties by the stitched id)."""
    if not len(rows):
        return rows
    ids, inv = np.unique(rows.track_id, return_inverse=True)
    first = np.full(len(ids), np.iinfo(np.int64).max)
    np.minimum.at(first, inv, rows.frame_id)
    order = np.lexsort((ids, first))
    new = np.empty(len(ids), np.int64)
    new[order] = np.arange(1, len(ids) + 1)
    return rows.with_ids(new[inv]).sorted()


def _table(rows: TrackRows) -> pa.Table:
    if not len(rows):
        return ps.TRACKS.empty()
    return ps.TRACKS.table({
        "track_id": rows.track_id, "frame_id": rows.frame_id,
        "u_px": rows.uv[:, 0], "v_px": rows.uv[:, 1],
        "x1_px": rows.box[:, 0], "y1_px": rows.box[:, 1], "x2_px": rows.box[:, 2], "y2_px": rows.box[:, 3],
        "visible": rows.visible, "source": np.where(rows.detected, "detected", "propagated").tolist(),
        "score": pa.array(rows.score, mask=~np.isfinite(rows.score), type=pa.float32()),
    }, where="track tracks")


def _input_report(config: TrackConfig, frame_ids, det_frame, det_scores, poses: Poses) -> dict:
    with_det = np.unique(det_frame)
    no_det = np.setdiff1d(frame_ids, with_det)
    no_pose = np.setdiff1d(frame_ids, poses.frame_id)
    return {
        "tracker": config.tracker,
        "motion_prior": config.motion_prior.mode if config.tracker == "points" else None,
        "frames": int(len(frame_ids)),
        "frames_without_detections": _problem(no_det),
        "frames_without_pose": _problem(no_pose),
        "detections": int(len(det_frame)),
        "detections_query_score": int((det_scores >= config.points.min_query_score).sum()),
    }


def _problem(frame_ids) -> dict:
    ids = [int(i) for i in frame_ids]
    return {"count": len(ids), "first_frame_ids": ids[:FIRST_IDS]}


def _empty_tracks_report() -> dict:
    return {"frames_decoded": 0, "undecodable_frames": _problem([]), "images_used": False,
            "windows": {"count": 0, "frames_tracked": 0, "boundaries": 0, "joined": 0, "started_at_boundary": 0},
            "tracks": {"candidates": 0, "dropped_short": 0, "kept": 0, "mean_visible_frames": 0.0},
            "rows": {"total": 0, "visible": 0, "detected": 0, "propagated": 0},
            "flow": {}, "timing_s": {"read": 0.0, "decode": 0.0, "track": 0.0}}


def _result_report(config, results, stitched, counts, rows: TrackRows, needs_images: bool, n_frames: int) -> dict:
    # overlapping windows both read the overlap frames: count each frame once
    undecodable = sorted({f for r in results for f in r.stats.get("undecodable", [])})
    frames = sum(r.stats["frames"] for r in results)
    n_tracks = int(len(np.unique(rows.track_id))) if len(rows) else 0
    extra = {k: int(sum(r.stats.get(k, 0) for r in results))
             for k in ("flow_points", "flow_rejected_by_prior", "duplicates_folded")
             if any(k in r.stats for r in results)}
    return {
        "frames_decoded": (n_frames - len(undecodable)) if needs_images else 0,
        "undecodable_frames": _problem(undecodable),
        "images_used": needs_images,
        "windows": {"count": len(results), "frames": config.windows.frames,
                    "overlap_frames": config.windows.overlap_frames, "frames_tracked": int(frames), **stitched},
        "tracks": {"candidates": counts["tracks_before"], "dropped_short": counts["tracks_short"], "kept": n_tracks,
                   "mean_visible_frames": float(rows.visible.sum() / n_tracks) if n_tracks else 0.0},
        "rows": {"total": int(len(rows)), "visible": int(rows.visible.sum()), "detected": int(rows.detected.sum()),
                 "propagated": int((~rows.detected).sum())},
        "flow": extra,
        "timing_s": {k: float(sum(r.stats.get(f"{k}_s", 0.0) for r in results)) for k in ("read", "decode", "track")},
    }


__all__ = ["TrackConfig", "track"]
