"""Stage semantic: LiDAR scans + refined poses + 2D evidence -> labelled map, fruit clusters, canopy, occupancy.

Paper 004 §2.2: the map (scans in ENU, voxel grid, outlier removal), ground by CSF, the map projected into every
frame with the depth check and the 3D box constraint, log-odds fusion (partitioned by frames, summed exactly),
the argmax, the multi-scale column grid, the completion of unseen points (height prior, trunk and leader zones),
the KNN smoothing and, when set, the LiDAR intensity's class bands; then DBSCAN fruit clusters, trunks and canopy
metrics per tree, and the 2D occupancy grid.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas import semantic as ss
from schemas.semantic import ABLATION_STEPS, UNLABELLED, MapClass
from schemas.table import TableRef
from schemas.types import Intrinsics
from stages.common import ground as gr
from stages.common.images import decode_frame
from stages.common.lidarmap import LidarMap, concat, remove_outliers, thin, voxel_grid
from stages.common.occupancy import GroundHeight, occupancy_grid
from stages.common.poses import Poses
from stages.parallel import PartitionMap, chunk_ranges, serial_map
from stages.semantic import canopy as cn
from stages.semantic import mapbuild as mb
from stages.semantic.clusters import fruit_clusters
from stages.semantic.completion import complete
from stages.semantic.config import SemanticConfig
from stages.semantic.consistency import grid_refine, knn_smooth
from stages.semantic.extrinsic import resolve_extrinsic
from stages.semantic.fusion import (
    ColumnIndex,
    Partial,
    Steps,
    accumulate,
    argmax_labels,
    depth_filter,
    frame_evidence,
    pixel_columns,
    reduce,
    view,
)
from stages.semantic.masks import make_segmenter
from stages.semantic.ply import write_ply
from stages.semantic.reflectance import apply_bands

log = logging.getLogger(__name__)

COLUMN_CELL_M = 0.5
"""XY column size of the index a frame reads its nearby map points from [m]"""
GROUND_CELL_M = 0.5
"""XY cell of the local ground height that points' heights are measured from [m]"""


def heights_above_ground(ground_xyz: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Height ``(N,)`` [m] of ``xyz (N, 3)`` above the median ground of its ``GROUND_CELL_M`` cell."""
    return GroundHeight.from_ground(ground_xyz, GROUND_CELL_M, xyz[:, :2]).above(xyz)


def variants(config: SemanticConfig) -> dict[str, Steps]:
    """The fusions to run: the configured one (``final``) and, with ``ablation``, projection only and + depth."""
    f = config.fusion
    out = {"final": Steps(f.depth_check, f.box_constraint)}
    if config.ablation:
        out.update(projection=Steps(False, False), depth_check=Steps(True, False), box_3d=Steps(True, True))
    return out


def fuse_partition(frames: TableRef, det: dict[int, tuple[np.ndarray, np.ndarray]], poses: Poses, K: Intrinsics,
                   index: ColumnIndex, config: SemanticConfig, groups: tuple[int, int]) -> dict[str, Partial]:
    """The summed evidence of the frames in row groups ``[start, stop)`` for every fusion variant."""
    part = frames.read(row_groups=list(range(*groups)))
    seg = make_segmenter(config.segmenter)
    named = variants(config)
    steps = {st: name for name, st in reversed(list(named.items()))}  # one fusion per distinct set of gates
    depths = {st.depth_check for st in steps}
    seen: dict[Steps, list] = {k: [] for k in steps}
    hits: dict[Steps, list] = {k: [] for k in steps}
    fids = part.column("frame_id").to_numpy()
    rows, found = poses.rows(fids)
    found &= fids % config.fusion.frame_stride == 0
    cols = [part.column(c).to_pylist() for c in ("encoding", "width_px", "height_px", "image", "path")]
    n = 0
    for k, (r, ok) in enumerate(zip(rows, found, strict=True)):
        if not ok:
            continue
        image = decode_frame(*(c[k] for c in cols))
        if image is None:
            continue
        n += 1
        masks = seg.segment(image)
        boxes, scores = det.get(int(poses.frame_id[r]), (np.zeros((0, 4)), np.zeros(0)))
        seen_all = view(index, K, poses.R_wc[r], poses.centre[r], config.fusion, False)
        views = {False: seen_all, True: depth_filter(seen_all, K, config.fusion)}
        columns = {d: pixel_columns(v, K) for d, v in views.items() if len(boxes) and d in depths}
        for st in steps:
            v = views[st.depth_check]
            i, c, inc = frame_evidence(v, masks, boxes, scores, K, config.fusion, st, columns.get(st.depth_check))
            seen[st].append(v.idx)
            hits[st].append((v.idx[i], c, inc))
    sums = {st: accumulate(seen[st], hits[st], n, len(index.xyz)) for st in steps}
    return {name: sums[st] for name, st in named.items()}


def _detections_by_frame(detections: pa.Table) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    fid = detections.column("frame_id").to_numpy()
    boxes = np.stack([detections.column(c).to_numpy() for c in ("x1_px", "y1_px", "x2_px", "y2_px")], 1)
    score = detections.column("score").to_numpy()
    order = np.argsort(fid, kind="stable")
    fid, boxes, score = fid[order], boxes[order], score[order]
    u, first = np.unique(fid, return_index=True)
    ends = np.r_[first[1:], len(fid)]
    return {int(f): (boxes[a:b].astype(np.float64), score[a:b].astype(np.float64)) for f, a, b in zip(u, first, ends)}


def load_map(lidar: TableRef, poses: Poses, T_cl: np.ndarray, config: SemanticConfig
              ) -> tuple[LidarMap, np.ndarray, dict, int, int, np.ndarray]:
    """The map, its ground mask, the ground note, scans kept and dropped, and each map point's representative
    return intensity: voxel grid, CSF on it, the ground thinned to ``ground_voxel_m``, the statistical outlier
    filter on the rest (where the fusion needs clean points). The scans are streamed and each temporary freed
    as soon as the next step has what it needs (:mod:`stages.semantic.mapbuild`, :mod:`stages.common.lidarmap`)."""
    m = config.map
    cloud, returns = mb.enu_cloud(lidar, poses, T_cl, m.max_pose_gap_ns, m.max_range_m)
    scans_kept, scans_dropped = cloud.scans_kept, cloud.scans_dropped
    grid = voxel_grid(cloud, m.voxel_m)
    del cloud
    is_ground, note = _ground(grid.xyz, config)
    ground = thin(grid.take(is_ground), m.ground_voxel_m)
    rest = grid.take(~is_ground)
    raw_points, n_voxels = grid.raw_points, len(grid.xyz)
    del grid
    rest = remove_outliers(rest, m.sor_neighbours, m.sor_std_ratio)
    lm = concat(ground, rest)
    log.info("lidar map: %d raw points -> %d voxels of %.3f m (%d ground, thinned to %d), %d outliers removed",
             raw_points, n_voxels, m.voxel_m, int(is_ground.sum()), len(ground.xyz), rest.outliers)
    inten = returns.at(lm.scan_id, lm.point_index)
    return lm, np.r_[np.ones(len(ground.xyz), bool), np.zeros(len(rest.xyz), bool)], note, scans_kept, \
        scans_dropped, inten


def _ground(xyz: np.ndarray, config: SemanticConfig) -> tuple[np.ndarray, dict]:
    csf = gr.csf_ground(xyz, config.ground)
    plane, _ = gr.plane_ground(xyz, config.baseline_plane_distance_m)
    n = max(len(xyz), 1)
    union = int((csf | plane).sum())
    return csf, {"csf_ground_points": int(csf.sum()), "csf_share": float(csf.sum() / n),
                 "plane_ground_points": int(plane.sum()), "plane_share": float(plane.sum() / n),
                 "agreement_iou": float((csf & plane).sum() / union) if union else 0.0,
                 "csf_plane_residual_m": _finite(gr.ground_residual_m(xyz, csf))}


def _finite(v: float) -> float:
    return float(v) if np.isfinite(v) else -1.0


@dataclass(frozen=True)
class Fused:
    """The partitions' sums reduced: ``logodds (M, 3)`` in quanta of ``fusion.logodds_quantum`` and
    ``n_obs (M,)`` of the final fusion (int32 where they fit, else int64), the labels ``(M,) int8`` of each ablation variant that ran, ``frames``
    fused."""

    logodds: np.ndarray
    n_obs: np.ndarray
    variants: dict[str, np.ndarray]
    frames: int


def reduce_partitions(parts: list[dict[str, Partial]], n_points: int) -> Fused:
    """The dense sums of the final fusion and the argmax of every other variant, one dense sum at a time (a
    variant whose partials are the final fusion's is not summed again), so that the caller can free ``parts``."""
    final, n_obs = (_compact(a) for a in reduce([p["final"] for p in parts], n_points))
    done: dict[tuple[int, ...], np.ndarray] = {tuple(id(p["final"]) for p in parts): argmax_labels(final)}
    variants = {}
    for s in ("projection", "depth_check", "box_3d"):
        if parts and s in parts[0]:
            same = tuple(id(p[s]) for p in parts)
            if same not in done:
                done[same] = argmax_labels(reduce([p[s] for p in parts], n_points)[0])
            variants[s] = done[same]
    return Fused(final, n_obs, variants, sum(p["final"].frames for p in parts))


def _compact(a: np.ndarray) -> np.ndarray:
    """Integers ``a`` as int32 when they fit (the same values; half the memory while the map is refined)."""
    return a.astype(np.int32) if not a.size or np.abs(a).max() < 2 ** 31 else a


def label_map(fused: Fused, xyz: np.ndarray, height: np.ndarray, trunk_m: np.ndarray | None,
              intensity: np.ndarray, config: SemanticConfig) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Refine the fused labels: final labels ``(M,)`` and the ablation's labels by step name. ``height (M,)``
    [m] above the ground and ``trunk_m (M,)`` [m] XY distance to the nearest trunk (for the completion's
    leader zone; None when it is off),
    ``intensity (M,)`` of the representative returns (for the reflectance bands)."""
    labels = argmax_labels(fused.logodds)
    ablation = {s: np.full(len(xyz), UNLABELLED, np.int8) for s in ABLATION_STEPS[:-1]}
    ablation.update(fused.variants)
    g = config.grid
    if g.enabled:
        labels = grid_refine(xyz, labels, g.resolutions_m, g.gamma, g.relabel == "unlabelled")
    if config.ablation:
        ablation["grid"] = labels.copy()
    if config.completion.enabled:
        labels = complete(labels, height, config.completion, trunk_m)
    if config.smooth.enabled:
        labels = knn_smooth(xyz, labels, config.smooth.k, config.smooth.majority, config.smooth.threads)
    if config.reflectance.enabled:
        labels = apply_bands(labels, intensity, height, config.reflectance)
    return labels, ablation


def semantic(lidar: TableRef, poses_refined: pa.Table, detections: pa.Table, frames: TableRef, camera: pa.Table,
             transforms: pa.Table | None = None, sensor_frames: pa.Table | None = None,
             extrinsic_file: Sequence[Path] | None = None, *, config: SemanticConfig, workdir: Path,
             pmap: PartitionMap = serial_map) -> dict:
    """Build the semantic LiDAR map.

    Inputs: ``lidar`` (lazy LIDAR), ``poses_refined`` (camera-to-ENU per frame), ``detections``, ``frames``
    (lazy FRAMES), ``camera`` (CAMERA), ``transforms`` and ``sensor_frames`` (ingest's /tf_static and sensor
    frame ids), ``extrinsic_file`` (the resolved ``semantic.extrinsic_file``, when set).

    Outputs: ``semantic_points`` (SEMANTIC_POINTS), ``fruit_clusters`` (FRUIT_CLUSTERS), ``canopy`` (CANOPY),
    ``occupancy`` (OCCUPANCY), ``semantic_report`` and the file ``semantic_map_ply`` (class-coloured PLY).
    """
    if lidar.num_rows == 0:
        return _without_lidar(workdir)
    K = Intrinsics.from_camera_table(camera)
    cam_frame = camera.column("camera_frame")[0].as_py() if camera.num_rows else ""
    T_cl, source = resolve_extrinsic(transforms, sensor_frames, cam_frame, config,
                                     Path(extrinsic_file[0]) if extrinsic_file else None)
    poses = Poses.from_table(poses_refined)
    clock = _Clock()
    lm, is_ground, ground_note, scans, scans_dropped, intensity = load_map(lidar, poses, T_cl, config)
    clock.lap("map and ground")
    above = ~is_ground
    xyz = lm.xyz[int(is_ground.sum()):]  # load_map puts the ground first: the rest is the tail, a view not a copy

    index = ColumnIndex.build(xyz, COLUMN_CELL_M)
    tasks = chunk_ranges(frames.num_row_groups, config.fusion.row_groups_per_task)
    fn = partial(fuse_partition, frames, _detections_by_frame(detections), poses, K, index, config)
    parts = pmap(fn, tasks) if tasks else []
    fused = reduce_partitions(parts, len(xyz))
    del parts, fn, index  # the partials and the column index are not needed again
    clock.lap("fusion")
    height = heights_above_ground(lm.xyz[is_ground], xyz)
    along = cn.row_direction(poses.centre)
    trees = cn.find_trees(xyz, height, along)
    leader = config.completion.enabled and config.completion.leader_radius_m is not None
    labels, ablation = label_map(fused, xyz, height, cn.trunk_distance(xyz[:, :2], trees) if leader else None,
                                           intensity[above], config)
    clock.lap("refinement")

    cls = np.full(len(lm.xyz), int(MapClass.GROUND), np.int8)
    cls[above] = labels
    cp = config.canopy
    canopy = cn.canopy_metrics(xyz, height, labels, trees, along, cp.tree_radius_m, cp.voxel_m,
                               cp.height_percentile, cp.width_percentile)
    fruit = labels == MapClass.FRUIT
    cl = fruit_clusters(xyz[fruit], config.clusters, poses.centre[:, :2])
    cl_tree = cn.assign(cl.centre[:, :2], trees, along, config.canopy.tree_radius_m) if len(cl.centre) else \
        np.zeros(0, np.int64)
    occ = occupancy_grid(xyz, height, config.occupancy.cell_m, config.occupancy.min_height_m,
                         config.occupancy.max_height_m, config.occupancy.min_points)

    clock.lap("clusters, canopy, occupancy")
    del height, intensity, fruit  # not needed for the tables: free them before the largest is built
    q = config.fusion.logodds_quantum
    L, n_obs, frames_fused = fused.logodds, fused.n_obs, fused.frames
    full = lambda a, fill, dtype: _scatter(a, above, fill, dtype)
    points = ss.SEMANTIC_POINTS.table({
        "x_m": lm.xyz[:, 0], "y_m": lm.xyz[:, 1], "z_m": lm.xyz[:, 2], "class_id": cls,
        **{f"logodds_{c}": full(L[:, k].astype(np.float64) * q, 0, np.float32)
           for k, c in enumerate(("wood", "leaf", "fruit"))}, "n_observations": full(n_obs, 0, np.int32),
        "n_raw": lm.n_raw.astype(np.int32), "scan_id": lm.scan_id.astype(np.int32),
        "point_index": lm.point_index.astype(np.int32),
        **{f"class_{s}": full(ablation[s], int(MapClass.GROUND), np.int8) for s in ABLATION_STEPS[:-1]},
    }, where="semantic semantic_points")
    n_cl_tree = np.bincount(cl_tree[cl_tree >= 0], minlength=len(trees.base)) if len(trees.base) else np.zeros(0)
    clusters = ss.FRUIT_CLUSTERS.table({
        "cluster_id": np.arange(len(cl.centre), dtype=np.int64), "x_m": cl.centre[:, 0], "y_m": cl.centre[:, 1],
        "z_m": cl.centre[:, 2], "extent_x_m": cl.extent[:, 0], "extent_y_m": cl.extent[:, 1],
        "extent_z_m": cl.extent[:, 2], "radius_m": cl.radius, "n_points": cl.n_points.astype(np.int32),
        "tree_id": cl_tree.astype(np.int64),
        "row_id": np.where(cl_tree >= 0, trees.row[np.maximum(cl_tree, 0)] if len(trees.row) else -1, -1).astype(np.int32),
    }, where="semantic fruit_clusters")
    vol = np.nan_to_num(canopy.volume)
    canopy_t = ss.CANOPY.table({
        "tree_id": np.arange(len(trees.base), dtype=np.int64), "row_id": trees.row.astype(np.int32),
        "x_m": trees.base[:, 0], "y_m": trees.base[:, 1], "z_m": trees.base[:, 2],
        "height_m": canopy.height, "width_m": canopy.width, "length_m": canopy.length, "volume_m3": canopy.volume,
        "leaf_points": canopy.leaf_points,
        "leaf_density_per_m3": np.where(vol > 0, canopy.leaf_points / np.where(vol > 0, vol, 1), np.nan),
        "fruit_clusters": n_cl_tree.astype(np.int32),
    }, where="semantic canopy")
    c = occ.centres()
    occupancy = ss.OCCUPANCY.table({
        "ix": occ.ix, "iy": occ.iy, "x_m": c[:, 0], "y_m": c[:, 1], "cell_m": np.full(len(c), occ.cell_m),
        "n_points": occ.n_points, "max_height_m": occ.max_height_m}, where="semantic occupancy")

    ply = write_ply(Path(workdir) / "semantic_map.ply", lm.xyz, cls)
    names = {int(k): k.name.lower() for k in MapClass}
    counts = {names.get(int(k), "unlabelled"): int((cls == k).sum()) for k in (0, 1, 2, 3, -1)}
    report = {
        "map": {"scans": scans, "scans_without_pose": scans_dropped, "raw_points": lm.raw_points,
                "voxels": len(lm.xyz), "outliers_removed": lm.outliers, "voxel_m": config.map.voxel_m},
        "ground": ground_note,
        "fusion": {"extrinsic_source": source, "T_camera_lidar": T_cl.tolist(), "segmenter": config.segmenter.backend,
                   "frames": frames_fused, "tasks": len(tasks), "points": len(xyz),
                   "observed_points": int((n_obs > 0).sum()), "labelled_by_camera": int((L != 0).any(1).sum()),
                   "class_counts": counts},
        "fruit_clusters": len(cl.centre), "trees": len(trees.base),
        "rows": int(trees.row.max() + 1) if len(trees.row) else 0,
        "occupied_cells": len(occ.ix), "occupancy_cell_m": occ.cell_m,
    }
    log.info("semantic: %d map points (%d ground), %d frames fused, labels %s, %d fruit clusters, %d trees",
             len(lm.xyz), int(is_ground.sum()), frames_fused, counts, len(cl.centre), len(trees.base))
    return {"semantic_points": points, "fruit_clusters": clusters, "canopy": canopy_t, "occupancy": occupancy,
            "semantic_report": report, "semantic_map_ply": ply}


NO_LIDAR = "the semantic map needs LiDAR scans: this run has none (ingest.lidar is empty); semantic built no map"


def _without_lidar(workdir: Path) -> dict:
    """Empty, valid outputs and the reason, so that the rest of the DAG runs for a camera-only recording."""
    log.warning(NO_LIDAR)
    ply = write_ply(Path(workdir) / "semantic_map.ply", np.zeros((0, 3)), np.zeros(0, np.int8))
    report = {"skipped": NO_LIDAR, "map": None, "ground": None, "fusion": None, "fruit_clusters": 0, "trees": 0,
              "rows": 0, "occupied_cells": 0, "occupancy_cell_m": 0.0}
    return {"semantic_points": ss.SEMANTIC_POINTS.empty(), "fruit_clusters": ss.FRUIT_CLUSTERS.empty(),
            "canopy": ss.CANOPY.empty(), "occupancy": ss.OCCUPANCY.empty(), "semantic_report": report,
            "semantic_map_ply": ply}


class _Clock:
    """Logs the wall time of each step of the stage."""

    def __init__(self):
        import time

        self._now = time.perf_counter
        self._t, self._c = self._now(), time.process_time()

    def lap(self, what: str) -> None:
        import time

        t, c = self._now(), time.process_time()
        log.info("semantic: %s in %.1f s (%.1f s CPU)", what, t - self._t, c - self._c)
        self._t, self._c = t, c


def _scatter(values: np.ndarray, mask: np.ndarray, fill, dtype) -> np.ndarray:
    out = np.full(len(mask), fill, dtype)
    out[mask] = values
    return out
