"""Stage placerec: LiDAR keyframes along the fused trajectory, their place descriptors, a FAISS index and, with
``reference_run``, every keyframe's top-k candidates in that run's index.

A run without LiDAR scans gets an empty (valid) descriptors table and index and a report saying why, so the
rest of the DAG runs on.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas import placerec as ps
from schemas.errors import InputDataError
from schemas.reports.placerec import IndexInfo, PlacerecReport, QueryInfo
from schemas.table import TableRef, read_table
from stages.placerec.config import PlacerecConfig
from stages.placerec.describe import Described, describe
from stages.placerec.index import build_index, kind_of, load_index, save_index
from stages.placerec.keyframes import Keyframes, select_keyframes
from stages.placerec.retrieve import retrieve

log = logging.getLogger(__name__)

INDEX_FILE = "index.faiss"
NO_LIDAR = "place recognition needs LiDAR scans: this run has none (ingest.lidar is empty); placerec wrote no keyframe"


def placerec(lidar: TableRef, poses_enu: pa.Table, *, config: PlacerecConfig, workdir: Path,
             reference: list[Path] | None = None, weights: list[Path] | None = None) -> dict:
    """Describe the run's keyframes, index them, and query ``reference`` (its descriptors table and index).

    Outputs: ``descriptors`` (:data:`schemas.placerec.DESCRIPTORS`), ``index`` (a FAISS file, entry i =
    keyframe i), ``candidates`` (:data:`schemas.placerec.CANDIDATES`, empty without a reference) and the
    ``placerec_report``.
    """
    scans = _scan_stamps(lidar)
    kf = select_keyframes(scans[0], scans[1], poses_enu.column("stamp_ns").to_numpy(),
                          np.stack([poses_enu.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1), config)
    skipped = None
    if not len(scans[0]):
        skipped = NO_LIDAR
        log.warning(NO_LIDAR)
    points = _read_points(lidar, kf.scan_id)
    if weights:
        config = config.model_copy(update={"weights": str(weights[0])})
    t0 = time.perf_counter()
    desc = describe(points, config)
    ms = 1e3 * (time.perf_counter() - t0) / max(kf.n, 1)
    table = _descriptor_table(kf, desc, points)
    index = build_index(desc.keys, config.index, dim=desc.key_dim)
    index_path = save_index(index, Path(workdir) / INDEX_FILE)
    candidates, query = _query(config, kf, desc, reference)
    log.info("placerec: %d scans, %d keyframes in %d segments, %s %.2f ms/scan", len(scans[0]), kf.n, kf.segments,
             config.descriptor, ms)
    report = PlacerecReport(descriptor=config.descriptor, skipped=skipped, scans=len(scans[0]), keyframes=kf.n,
                            keyframe_spacing_m=config.keyframe_spacing_m, segments=kf.segments, ms_per_scan=ms,
                            index=IndexInfo(kind=kind_of(index), entries=int(index.ntotal), dim=desc.key_dim,
                                            file=INDEX_FILE),
                            query=query)
    return {"descriptors": table, "index": index_path, "candidates": candidates, "placerec_report": report}


def _scan_stamps(lidar: TableRef) -> tuple[np.ndarray, np.ndarray]:
    """One ``(scan_id, stamp_ns)`` per scan, in scan order."""
    t = lidar.read(columns=["scan_id", "stamp_ns"])
    sid = t.column("scan_id").to_numpy()
    if not len(sid):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    first = np.flatnonzero(np.concatenate([[True], np.diff(sid) != 0]))
    return sid[first].astype(np.int64), t.column("stamp_ns").to_numpy()[first]


def _read_points(lidar: TableRef, scan_ids: np.ndarray) -> list[np.ndarray]:
    """The ``(N, 3)`` float32 points of each wanted scan, reading only the row groups that hold them."""
    if not len(scan_ids):
        return []
    meta = pq.ParquetFile(lidar.path).metadata
    sid = lidar.read(columns=["scan_id"]).column("scan_id").to_numpy()
    bounds = np.cumsum([0] + [meta.row_group(g).num_rows for g in range(meta.num_row_groups)])
    want = np.isin(sid, scan_ids)
    groups = sorted(set(np.searchsorted(bounds, np.flatnonzero(want), side="right") - 1))
    t = lidar.read(columns=["scan_id", "x_m", "y_m", "z_m"], row_groups=groups)
    s = t.column("scan_id").to_numpy()
    xyz = np.stack([t.column(k).to_numpy() for k in ("x_m", "y_m", "z_m")], 1).astype(np.float32)
    order = np.argsort(s, kind="stable")
    s, xyz = s[order], xyz[order]
    lo, hi = np.searchsorted(s, scan_ids, side="left"), np.searchsorted(s, scan_ids, side="right")
    return [xyz[a:b] for a, b in zip(lo, hi)]


def _list_column(rows: np.ndarray) -> pa.Array:
    rows = np.asarray(rows, np.float32)
    width = rows.shape[1] if rows.ndim == 2 else 0
    offsets = np.arange(len(rows) + 1, dtype=np.int32) * width
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(rows.reshape(-1), pa.float32()))


def _descriptor_table(kf: Keyframes, desc: Described, points: list[np.ndarray]) -> pa.Table:
    return ps.DESCRIPTORS.table({
        "keyframe_id": np.arange(kf.n, dtype=np.int32), "scan_id": kf.scan_id.astype(np.int32),
        "stamp_ns": kf.stamp_ns, "x_m": kf.xyz[:, 0], "y_m": kf.xyz[:, 1], "z_m": kf.xyz[:, 2],
        "heading_deg": kf.heading_deg, "travel_m": kf.travel_m, "segment_id": kf.segment_id,
        "corridor_offset_m": kf.corridor_offset_m, "n_points": np.array([len(p) for p in points], np.int32),
        "descriptor": _list_column(desc.descriptors.reshape(kf.n, int(np.prod(desc.descriptors.shape[1:])))),
        "key": _list_column(desc.keys)},
        where="placerec descriptors")


def reference_descriptors(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps, descriptors ``(N, D)`` and keys ``(N, d)`` of a descriptors table written by this stage."""
    t = read_table(str(path), ps.DESCRIPTORS)

    def rows(name: str) -> np.ndarray:
        col = t.column(name).combine_chunks()
        n = len(col)
        flat = col.flatten().to_numpy(zero_copy_only=False).astype(np.float32)
        return flat.reshape(n, -1) if n else np.zeros((0, 1), np.float32)

    return t.column("stamp_ns").to_numpy(), rows("descriptor"), rows("key")


def described_from_table(path: Path, config: PlacerecConfig) -> tuple[Described, np.ndarray]:
    """A run's descriptors as written by this stage (no recomputation) and their stamps."""
    stamp, d, keys = reference_descriptors(path)
    sc = config.descriptor == "scan_context"
    if sc:
        d = d.reshape(len(d), config.scan_context.rings, config.scan_context.sectors)
    return Described(descriptors=d, keys=keys, scan_context=sc), stamp


def query_reference(config: PlacerecConfig, desc: Described, ref_table: Path, ref_index: Path) -> tuple:
    """Matches of ``desc`` in the reference run (its descriptors table and index file) and the ms per query."""
    ref_stamp, ref_desc, _ = reference_descriptors(ref_table)
    index = load_index(ref_index, nprobe=config.index.nprobe)
    if len(ref_desc) and ref_desc.shape[1] != desc.descriptors.reshape(len(desc.keys), -1).shape[1]:
        raise InputDataError(f"{ref_table}: reference descriptors have length {ref_desc.shape[1]}, this run's "
                             f"{config.descriptor} descriptors {desc.descriptors[0].size}: describe both runs alike")
    t0 = time.perf_counter()
    sc = desc.descriptors if desc.scan_context else None
    m = retrieve(index, desc.keys, config.top_k, query_sc=sc,
                 ref_sc=ref_desc.reshape(len(ref_desc), *desc.descriptors.shape[1:]) if sc is not None else None,
                 candidates=config.scan_context.candidates)
    ms = 1e3 * (time.perf_counter() - t0) / max(len(desc.keys), 1)
    return m, ref_stamp, int(index.ntotal), ms


def candidate_table(m, q_stamp: np.ndarray, ref_stamp: np.ndarray) -> pa.Table:
    ok = m.ids >= 0
    qi, rank = np.nonzero(ok)
    ref = m.ids[ok]
    return ps.CANDIDATES.table({
        "query_keyframe_id": qi.astype(np.int32), "query_stamp_ns": q_stamp[qi].astype(np.int64),
        "reference_keyframe_id": ref.astype(np.int32), "reference_stamp_ns": ref_stamp[ref].astype(np.int64),
        "rank": (rank + 1).astype(np.int32), "distance": m.distance[ok], "yaw_shift_deg": m.yaw_shift_deg[ok]},
        where="placerec candidates")


def _query(config: PlacerecConfig, kf: Keyframes, desc: Described,
           reference: list[Path] | None) -> tuple[pa.Table, QueryInfo | None]:
    ref_run = config.reference_run
    if not reference or not ref_run:
        return ps.CANDIDATES.empty(), None
    m, ref_stamp, entries, ms = query_reference(config, desc, reference[0], reference[1])
    info = QueryInfo(reference_run=ref_run, reference_entries=entries, queries=kf.n, top_k=config.top_k,
                     ms_per_query=ms)
    return candidate_table(m, kf.stamp_ns, ref_stamp), info
