"""Stage detect: camera frames -> apple boxes per frame (``detections``) and a ``detect_report``."""

from __future__ import annotations

import logging
from functools import partial
from pathlib import Path
from typing import Sequence

import numpy as np
import pyarrow as pa

from schemas.errors import InputDataError
from schemas.perception import DETECTIONS
from schemas.table import TableRef
from schemas.types import Intrinsics
from stages.common.images import decode_frame
from stages.detect.backends import Detector, make_detector
from stages.detect.config import ColorConfig, DetectConfig, OnnxConfig
from stages.parallel import PartitionMap, chunk_ranges, serial_map

log = logging.getLogger(__name__)

FIRST_IDS = 10
"""frame ids listed per problem in the report (the count is always complete)"""


def detect(frames: TableRef, camera: pa.Table | None = None, model: Sequence[Path] | None = None, *,
           config: DetectConfig, pmap: PartitionMap = serial_map) -> dict:
    """Detect apples in every frame.

    Inputs: ``frames`` (lazy FRAMES artifact, read per partition of Parquet row groups) and, optionally,
    ``camera`` (the CAMERA artifact: its ``fx`` sets the colour detector's expected apple size when
    ``detect.color.apple_diameter_px`` is unset) and ``model`` (the resolved ONNX model file, when the
    engine resolves ``detect.onnx.model_path`` as a raw input; it replaces the configured path).

    Outputs: ``detections`` (DETECTIONS: one row per box, ``x1_px .. y2_px`` in full-frame pixels,
    ``det_id`` 0.. in descending score order within a frame, ``class_id`` 0 = apple) and
    ``detect_report``: backend, tasks, frame counts, the undecodable frames and the frames without
    detections (count and first ids), detections per frame, score quantiles, and for the colour
    detector the expected apple diameter and where it came from (config, camera or fallback).
    Undecodable frames and frames without detections are reported; fewer decodable frames than
    ``detect.min_decodable_share`` of them fail the stage (InputDataError, naming the first).
    """
    if model:
        config = config.model_copy(update={"onnx": config.onnx.model_copy(update={"model_path": str(model[0])})})
    config, size_note = with_expected_size(config, camera)
    n_groups = frames.num_row_groups
    parts = chunk_ranges(n_groups, config.row_groups_per_task)
    results = pmap(partial(detect_partition, frames, config), parts) if parts else []
    table, report = _assemble(results)
    report = {"backend": config.backend, "tasks": len(parts), **report, **size_note}
    if report["frames"] == 0:
        log.warning("detect: the run has no frames; writing an empty detections table")
    else:
        check_decodable(report["frames"], report["frames_decoded"], _first_undecodable(results), config)
    if report["undecodable_frames"]["count"]:
        log.warning("detect: %d of %d frames could not be decoded (first ids %s)",
                    report["undecodable_frames"]["count"], report["frames"],
                    report["undecodable_frames"]["first_frame_ids"])
    log.info("detect: %d detections in %d frames (%s backend), %d frames without detections",
             report["detections"], report["frames"], config.backend, report["frames_without_detections"]["count"])
    return {"detections": table, "detect_report": report}


def detect_partition(frames: TableRef, config: DetectConfig, groups: tuple[int, int]) -> dict:
    """Detections of the frames in row groups ``[start, stop)``: numpy columns plus problem frame ids."""
    part = frames.read(row_groups=list(range(*groups)))
    detector = make_detector(config)
    ids = part.column("frame_id").to_numpy()
    cols = [part.column(c).to_pylist() for c in ("encoding", "width_px", "height_px", "image", "path")]
    out_ids, out_det, out_boxes, out_scores, bad, empty = [], [], [], [], [], []
    first_bad = None
    for fid, enc, w, h, data, path in zip(ids, *cols, strict=True):
        image, size = decode_for(detector, enc, w, h, data, path)
        if image is None:
            bad.append(int(fid))
            first_bad = first_bad or (int(fid), enc, int(w), int(h), path)
            continue
        d = detector.detect(image, size)
        if not len(d):
            empty.append(int(fid))
            continue
        out_ids.append(np.full(len(d), fid, np.int64))
        out_det.append(np.arange(len(d), dtype=np.int32))
        out_boxes.append(d.boxes)
        out_scores.append(d.scores)
    return {
        "frames": len(ids), "undecodable": bad, "empty": empty, "first_undecodable": first_bad,
        "frame_id": np.concatenate(out_ids) if out_ids else np.zeros(0, np.int64),
        "det_id": np.concatenate(out_det) if out_det else np.zeros(0, np.int32),
        "boxes": np.concatenate(out_boxes) if out_boxes else np.zeros((0, 4), np.float32),
        "scores": np.concatenate(out_scores) if out_scores else np.zeros(0, np.float32),
    }


def decode_for(detector: Detector, encoding: str, width: int, height: int, data: bytes | None, path: str | None
               ) -> tuple[np.ndarray | None, tuple[int, int]]:
    """The frame decoded as small as ``detector`` takes it, and the frame's ``(width, height)`` [px].

    A reduced decode is sized by the frame's record (ingest reads it from the image header); a frame
    whose record has no size (``0 x 0``) is decoded in full and sized by its image.
    """
    r = detector.reduction_for(int(width), int(height)) if width > 0 and height > 0 else 1
    image = decode_frame(encoding, width, height, data, path, reduction=r)
    if image is None or r == 1:
        return image, (image.shape[1], image.shape[0]) if image is not None else (width, height)
    return image, (int(width), int(height))


def check_decodable(frames: int, decoded: int, first: tuple | None, config: DetectConfig) -> None:
    """Fail in one line when fewer than ``detect.min_decodable_share`` of the frames decode (or none does)."""
    if decoded and decoded >= config.min_decodable_share * frames:
        return
    where = ""
    if first is not None:
        fid, enc, w, h, path = first
        what = f"file {path}" if path else f"{w}x{h} px"
        where = f"; first: frame {fid}, encoding {enc!r}, {what}"
    raise InputDataError(f"{decoded} of {frames} frames decodable, below detect.min_decodable_share "
                         f"{config.min_decodable_share}{where} (see ingest_report.json topics.image.flagged)")


def _first_undecodable(results: list[dict]) -> tuple | None:
    firsts = [r["first_undecodable"] for r in results if r["first_undecodable"] is not None]
    return min(firsts) if firsts else None


def with_expected_size(config: DetectConfig, camera: pa.Table | None) -> tuple[DetectConfig, dict]:
    """``config`` with the colour detector's expected apple diameter fixed, and a note for the report.

    The diameter is ``detect.color.apple_diameter_px`` when set, else ``fx * fruit_diameter_m /
    canopy_distance_m`` from the CAMERA table, else ``fallback_diameter_px``. Other backends pass through.
    """
    if config.backend != "color":
        return config, {}
    c = config.color
    if c.apple_diameter_px is not None:
        d, source = c.apple_diameter_px, "config"
    elif camera is not None and camera.num_rows:
        fx = Intrinsics.from_camera_table(camera).fx
        d, source = fx * c.fruit_diameter_m / c.canopy_distance_m, "camera"
    else:
        d, source = c.fallback_diameter_px, "fallback"
    log.info("detect: expected apple diameter %.1f px (%s)", d, source)
    resolved = config.model_copy(update={"color": c.model_copy(update={"apple_diameter_px": float(d)})})
    return resolved, {"apple_diameter_px": float(d), "apple_diameter_source": source}


def _cat(results: list[dict], key: str, empty: np.ndarray) -> np.ndarray:
    return np.concatenate([r[key] for r in results]) if results else empty


def _assemble(results: list[dict]) -> tuple[pa.Table, dict]:
    fid = _cat(results, "frame_id", np.zeros(0, np.int64))
    boxes = _cat(results, "boxes", np.zeros((0, 4), np.float32)).reshape(-1, 4)
    scores = _cat(results, "scores", np.zeros(0, np.float32))
    table = DETECTIONS.table({
        "frame_id": fid, "det_id": _cat(results, "det_id", np.zeros(0, np.int32)),
        "x1_px": boxes[:, 0], "y1_px": boxes[:, 1], "x2_px": boxes[:, 2], "y2_px": boxes[:, 3],
        "score": scores, "class_id": np.zeros(len(fid), np.int16)}, where="detect detections")
    n = sum(r["frames"] for r in results)
    bad = [i for r in results for i in r["undecodable"]]
    empty = [i for r in results for i in r["empty"]]
    decoded = n - len(bad)
    per_frame = np.bincount(np.unique(fid, return_inverse=True)[1]) if len(fid) else np.zeros(0, int)
    per_frame = np.concatenate([per_frame, np.zeros(len(empty), int)])
    report = {
        "frames": n, "frames_decoded": decoded,
        "undecodable_frames": {"count": len(bad), "first_frame_ids": bad[:FIRST_IDS]},
        "frames_without_detections": {"count": len(empty), "first_frame_ids": empty[:FIRST_IDS]},
        "detections": int(len(fid)),
        "detections_per_frame": ({"mean": float(per_frame.mean()), "median": float(np.median(per_frame)),
                                  "max": int(per_frame.max())} if decoded else None),
        "score": (dict(zip(("min", "median", "max"), map(float, np.quantile(scores, [0, 0.5, 1])), strict=True))
                  if len(scores) else None),
    }
    return table, report


__all__ = ["ColorConfig", "DetectConfig", "OnnxConfig", "detect", "detect_partition", "with_expected_size"]
