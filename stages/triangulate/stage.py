"""Stage triangulate: tracks + frame poses -> one 3D apple centre per track (DLT, RANSAC, gates, de-dup)."""

from __future__ import annotations

import logging
from functools import partial

import numpy as np
import pyarrow as pa

from schemas.types import Intrinsics
from stages.parallel import PartitionMap, chunk_ranges, serial_map
from stages.triangulate.config import TriangulateConfig
from stages.triangulate.merge import apply_merges
from stages.triangulate.observations import gather
from stages.triangulate.ransac import BatchResult, triangulate_batch
from stages.triangulate.report import summarise
from stages.triangulate.tables import Verdicts, landmarks_table, observation_columns, observations_table

log = logging.getLogger(__name__)


def triangulate(tracks: pa.Table, frame_poses: pa.Table, camera: pa.Table, *, config: TriangulateConfig,
                pmap: PartitionMap = serial_map) -> dict:
    """Triangulate every track into a candidate apple landmark.

    Inputs: ``tracks`` (schemas.perception.TRACKS; visible rows are the observations), ``frame_poses``
    (schemas.georef.FRAME_POSES, camera-to-ENU ``T_wc`` per frame; frames without a finite pose give no
    observation), ``camera`` (schemas.sensors.CAMERA, rectified pinhole). Tracks are split into partitions
    of ``config.tracks_per_partition`` tracks and run through ``pmap``.

    Outputs: ``landmarks_init`` (one row per track id: ENU centre [m], statistics, status and reason),
    ``observations`` (every observation of an accepted landmark; merged tracks relabelled to the landmark
    they joined) and ``triangulate_report`` (counts per status and reason, dropped rows, merges).
    """
    intr = Intrinsics.from_camera_table(camera)
    batch, all_ids, dropped = gather(tracks, frame_poses)
    parts = [batch.take(lo, hi) for lo, hi in chunk_ranges(len(batch.track_id), config.tracks_per_partition)]
    results = pmap(partial(triangulate_batch, intrinsics=intr, config=config), parts) if parts else \
        [triangulate_batch(batch, intrinsics=intr, config=config)]
    verdicts = Verdicts.of(_concat(results))
    merged = apply_merges(batch, verdicts, intr, config)
    keep = (verdicts.status == "accepted") & ~merged.clustered
    observations = observations_table([observation_columns(batch, verdicts.result, keep), *merged.observations])
    landmarks = landmarks_table(all_ids, verdicts)
    report = summarise(landmarks, observations, dropped, merged.merges, merged.refused, len(parts))
    log.info("triangulate: %d tracks, %d accepted, %d merged, %d rejected (%s)", report["tracks"],
             report["accepted"], report["merged"], sum(report["rejected"].values()),
             ", ".join(f"{k} {v}" for k, v in report["rejected"].items()) or "none")
    return {"landmarks_init": landmarks, "observations_init": observations, "triangulate_report": report}


def _concat(results: list[BatchResult]) -> BatchResult:
    """One result from the partitions' results, in partition order."""
    return BatchResult(**{name: np.concatenate([getattr(r, name) for r in results])
                          for name in BatchResult.__dataclass_fields__})


__all__ = ["TriangulateConfig", "triangulate"]
