"""Generating one synthetic recording: the ROS bag and its truth folder (``sim.generate`` is its entry point).

``generate(params, out_dir, seed=..., bag_format=...)`` builds the world,
simulates the small sensor streams (fused and raw VIO poses, GNSS, IMU),
renders camera frames and LiDAR scans chunk by chunk (optionally in worker
processes) and writes every message in stamp order while streaming the
per-frame truth. Bag and truth are written under temporary names and renamed
when complete, so an interrupted run leaves no half output behind.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.errors import ConfigError
from schemas.ground_truth import SceneClass
from schemas.types import matrix_to_quat
from sim import stats
from sim.bag import FRAME_IDS, PRIORITY, TOPICS, BagWriter, Messages, bag_path
from sim.gnss import SERVICE, simulate_gnss
from sim.imu import simulate_imu
from sim.params import BagFormat, RecordingParams, SimParams
from sim.posenoise import fused_poses, vio_poses
from sim.studio import ChunkRenderer, plan_chunks
from sim.transforms import invert_T
from sim.truth import (
    BoxStream,
    TableStream,
    pose_columns,
    write_json,
    write_seqinfo,
    write_static,
    write_table,
)
from sim.world import World, build_world

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimResult:
    """What :func:`generate` wrote."""

    bag: Path
    """the ``.bag`` file or ROS 2 bag folder"""
    truth: Path
    """the truth folder (layout in ``schemas.ground_truth.TRUTH_FILES``)"""
    summary: dict
    """the contents of ``truth/summary.json``"""
    preview_frame: int
    """frame with the most labelled apples (the one a preview shows)"""


def default_workers() -> int:
    """Rendering processes when unspecified: one per CPU core, at most two."""
    return max(1, min(2, os.cpu_count() or 1))


class _SmallStreams:
    """The non-rendered messages, serialised up front and released window by window in stamp order."""

    def __init__(self, msgs: Messages, world: World, fused, vio, gnss, imu):
        cam = world.camera
        stamps, prio, roles, data = [], [], [], []

        def add(role: str, st: np.ndarray, payload: list[bytes]) -> None:
            stamps.append(np.asarray(st, np.int64))
            prio.append(np.full(len(st), PRIORITY[role], np.int8))
            roles.extend([role] * len(st))
            data.extend(payload)

        fs = world.frame_stamps
        tr = world.traj
        # one latched message at the start, as a robot's static_transform_publisher records it
        add("tf_static", np.array([world.start_ns]), [msgs.serialize(msgs.tf_static(int(world.start_ns), {
            FRAME_IDS["camera"]: tr.T_vc, FRAME_IDS["lidar"]: tr.T_vl}), "tf_static")])
        every = world.params.camera.info_every
        info_idx = np.arange(0, len(fs), every)
        add("camera_info", fs[info_idx], [msgs.serialize(msgs.camera_info(int(s), cam), "camera_info")
                                          for s in fs[info_idx]])
        qf = matrix_to_quat(fused.T[:, :3, :3])
        add("poses", fused.stamp_ns, [msgs.serialize(msgs.pose(int(s), FRAME_IDS["enu"], T, q), "poses")
                                      for s, T, q in zip(fused.stamp_ns, fused.T, qf)])
        qv = matrix_to_quat(vio.T[:, :3, :3])
        add("raw_vio", vio.stamp_ns, [msgs.serialize(msgs.pose(int(s), FRAME_IDS["odom"], T, q), "raw_vio")
                                      for s, T, q in zip(vio.stamp_ns, vio.T, qv)])
        add("gnss", gnss.stamp_ns, [msgs.serialize(msgs.navsatfix(int(s), lla, int(st), SERVICE, cov), "gnss")
                                    for s, lla, st, cov in zip(gnss.stamp_ns, gnss.lla, gnss.status, gnss.cov)])
        add("imu", imu.stamp_ns, [msgs.serialize(msgs.imu(int(s), q, w, a, imu.orientation_var, imu.gyro_var,
                                                          imu.accel_var), "imu")
                                  for s, q, w, a in zip(imu.stamp_ns, imu.quat, imu.gyro, imu.accel)])
        st = np.concatenate(stamps)
        pr = np.concatenate(prio)
        order = np.lexsort((np.arange(len(st)), pr, st))
        self.stamps = st[order]
        self.prio = pr[order]
        self.roles = [roles[i] for i in order]
        self.data = [data[i] for i in order]
        self._next = 0

    def until(self, stamp_ns: int | None) -> list[tuple[int, int, str, bytes]]:
        """Messages stamped before ``stamp_ns`` (None: all the rest) not released yet."""
        end = len(self.stamps) if stamp_ns is None else int(np.searchsorted(self.stamps, stamp_ns, side="left"))
        out = [(int(self.stamps[i]), int(self.prio[i]), self.roles[i], self.data[i]) for i in range(self._next, end)]
        self._next = max(self._next, end)
        return out


class _Tally:
    """Per-apple visibility counts, reprojection errors through the fused poses and the labelled observations."""

    def __init__(self, centres: np.ndarray, camera):
        self.centres = centres
        self.camera = camera
        self.n_visible = np.zeros(len(centres), np.int32)
        self.n_any = np.zeros(len(centres), np.int32)
        self.max_visibility = np.zeros(len(centres), np.float32)
        self.best_frame, self._best_n = 0, -1
        self._err: list[np.ndarray] = []
        self._obs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, frame_id: int, b, T_fused: np.ndarray) -> None:
        """Count the boxes of one frame; ``T_fused`` is that frame's fused camera pose."""
        self.n_any[b.apple[b.visible_px > 0]] += 1
        lab = b.apple[b.labelled]
        self.n_visible[lab] += 1
        np.maximum.at(self.max_visibility, b.apple, b.visibility)
        if len(lab) > self._best_n:
            self.best_frame, self._best_n = frame_id, len(lab)
        if len(lab):
            uv = b.uv[b.labelled]
            self._obs.append((lab, np.full(len(lab), frame_id), uv))
            Xc = (self.centres[lab] - T_fused[:3, 3]) @ T_fused[:3, :3]
            ok = Xc[:, 2] > 0.05
            self._err.append(np.linalg.norm(self.camera.project(Xc[ok]) - uv[ok], axis=1))

    def reprojection(self) -> np.ndarray:
        """Pixel distances between the true centres' projections through true and fused poses."""
        return np.concatenate(self._err) if self._err else np.zeros(0)

    def dlt_reprojection(self, T_fused: np.ndarray) -> np.ndarray:
        if not self._obs:
            return np.zeros(0)
        a, f, uv = (np.concatenate(x) for x in zip(*self._obs))
        return stats.dlt_reprojection(a, f, uv, T_fused, self.camera.K)


def _truth_object_ids(scan, apple_ids: np.ndarray) -> np.ndarray:
    """A scan's object ids with fruit returns named by the apple's truth id (its index until apples drop)."""
    fruit = scan.cls == SceneClass.FRUIT
    if not fruit.any():
        return scan.obj
    return np.where(fruit, apple_ids[np.where(fruit, scan.obj, 0)], scan.obj)


def _scene_doc(world: World, bag: Path, fmt: BagFormat, T_enu_odom: np.ndarray, seed: int) -> dict:
    p = world.params
    cam = world.camera
    tr = world.traj
    T_vi = tr.T_vc @ tr.T_ci
    T_cl = invert_T(tr.T_vc) @ tr.T_vl
    return {
        "preset": p.name, "seed": seed, "bag_format": fmt, "bag": bag.name,
        "origin": {"latitude_deg": p.site.latitude_deg, "longitude_deg": p.site.longitude_deg,
                   "altitude_m": p.site.altitude_m},
        "start_stamp_ns": int(world.start_ns),
        "end_stamp_ns": int(world.start_ns + round(tr.duration_s * 1e9)),
        "camera": {"frame_id": FRAME_IDS["camera"], "width_px": cam.width, "height_px": cam.height,
                   "fx_px": cam.fx, "fy_px": cam.fy, "cx_px": cam.cx, "cy_px": cam.cy, "fps": p.camera.fps,
                   "exposure_s": p.camera.exposure_s, "frames": len(world.frame_stamps)},
        "topics": dict(TOPICS),
        "frame_ids": dict(FRAME_IDS),
        "extrinsics": {"T_vehicle_camera": tr.T_vc.tolist(), "T_vehicle_lidar": tr.T_vl.tolist(),
                       "T_vehicle_imu": T_vi.tolist(), "T_camera_lidar": T_cl.tolist(),
                       "T_camera_imu": tr.T_ci.tolist()},
        "lever_arm_m": list(p.rig.lever_arm_m),
        "vio_odom_to_enu": T_enu_odom.tolist(),
        "sun": {"azimuth_deg": world.sun_azimuth_deg, "elevation_deg": world.sun_elevation_deg},
        "truth": {"rule": "labelled = visible_px >= min_visible_px and visibility >= min_visibility and the visible "
                          "box is at least min_box_side_px wide and high; boxes are the visible part's extent",
                  **p.truth.model_dump()},
        # a recording at the defaults (the orchard seed, day 0, forward drive) writes the scene it always wrote
        "params": p.model_dump(mode="json", exclude={"recording"} if p.recording == RecordingParams() else None),
        **({} if p.recording == RecordingParams() else
           {"recording": {"orchard_seed": seed, "recording_seed": world.recording_seed,
                          "days_after": p.recording.days_after,
                          "start_shift_ns": p.recording.start_shift_ns}}),
    }


def generate(params: SimParams, out_dir: Path, *, seed: int = 0, bag_format: BagFormat = "ros1",
             workers: int | None = None, frames_per_chunk: int = 16,
             progress: Callable[[int, int], None] | None = None) -> SimResult:
    """Write ``<out_dir>/<preset>.bag`` (or a ROS 2 bag folder) and ``<out_dir>/truth/`` for ``seed``.

    ``progress(done, total)``, when given, is called with the frames written so far after every chunk (a
    progress bar; it sees the work, it never changes a byte of it)."""
    out_dir = Path(out_dir)
    bag = bag_path(out_dir, bag_format, params.name)
    truth = out_dir / "truth"
    for p in (bag, truth):
        if p.exists():
            raise ConfigError(f"sim output {p} already exists; delete it or write to another folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    # written under a staging folder with their final names (a ROS 2 bag names its files after its folder)
    staging = out_dir / f".sim-staging-{bag.name}"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir()
    tmp_bag, tmp_truth = staging / bag.name, staging / truth.name
    tmp_truth.mkdir()
    try:
        summary, preview = _generate(params, seed, bag_format, tmp_bag, tmp_truth, bag,
                                     default_workers() if workers is None or workers <= 0 else workers,
                                     frames_per_chunk, progress or _no_progress)
        os.replace(tmp_bag, bag)
        os.replace(tmp_truth, truth)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return SimResult(bag=bag, truth=truth, summary=summary, preview_frame=preview)


def _no_progress(done: int, total: int) -> None:
    return None


def _generate(params: SimParams, seed: int, fmt: BagFormat, bag: Path, truth: Path, final_bag: Path, workers: int,
              frames_per_chunk: int, progress: Callable[[int, int], None]) -> tuple[dict, int]:
    t_start = time.perf_counter()
    world = build_world(params, seed)
    o, tr = world.orchard, world.traj
    fs = world.frame_stamps
    T_cam = tr.camera(world.t(fs))
    rec_seed = world.recording_seed
    fused = fused_poses(tr, T_cam, fs, world.start_ns, params.fused, rec_seed)
    vio, T_enu_odom = vio_poses(tr, T_cam, fs, world.start_ns, params.vio, rec_seed)
    gnss = simulate_gnss(tr, world.lever_arm, params.gnss, params.site, world.start_ns, rec_seed)
    imu = simulate_imu(tr, params.imu, params.site, world.start_ns, rec_seed)
    log.info("sim %s seed %d: %d frames (%dx%d @ %g fps), %d scans, %d apples, %.0f s of driving",
             params.name, seed, len(fs), world.camera.width, world.camera.height, params.camera.fps,
             len(world.scan_stamps), o.apples.n, tr.duration_s)

    chunks = plan_chunks(world, frames_per_chunk)
    tally = _Tally(o.apples.centre, world.camera)
    scan_points = np.zeros(len(world.scan_stamps), np.int32)
    ids = o.apples.ids
    boxes = BoxStream(truth, ids)
    labels = TableStream(truth, "lidar_labels")
    # the rendering workers start (and build their scene) while the small streams are serialised
    with ChunkRenderer(world, chunks, workers) as renders, BagWriter(bag, fmt) as w:
        msgs = w.messages
        small = _SmallStreams(msgs, world, fused, vio, gnss, imu)
        done = 0
        t_render = time.perf_counter()
        for k, out in enumerate(renders):
            nxt = int(fs[chunks[k + 1].f0]) if k + 1 < len(chunks) else None
            events = small.until(nxt)
            boxes.write([(f.frame_id, f.boxes) for f in out.frames])
            for f in out.frames:
                events.append((int(fs[f.frame_id]), PRIORITY["image"], "image",
                               msgs.serialize(msgs.image(int(fs[f.frame_id]), f.jpeg), "image")))
                tally.add(f.frame_id, f.boxes, fused.T[f.frame_id])
            for s in out.scans:
                st = int(world.scan_stamps[s.scan_id])
                events.append((st, PRIORITY["lidar"], "lidar",
                               msgs.serialize(msgs.pointcloud(st, s.scan.xyz, s.scan.intensity), "lidar")))
                scan_points[s.scan_id] = len(s.scan.xyz)
            if out.scans:
                labels.write({
                    "scan_id": np.concatenate([np.full(len(s.scan.xyz), s.scan_id, np.int32) for s in out.scans]),
                    "point_index": np.concatenate([np.arange(len(s.scan.xyz), dtype=np.int32) for s in out.scans]),
                    "class_id": np.concatenate([s.scan.cls for s in out.scans]),
                    "object_id": np.concatenate([_truth_object_ids(s.scan, ids) for s in out.scans])})
            events.sort(key=lambda e: (e[0], e[1]))
            for st, _, role, data in events:
                w.write(role, st, data)
            done += len(out.frames)
            progress(done, len(fs))
            if k % 20 == 0 or k + 1 == len(chunks):
                el = time.perf_counter() - t_render
                log.info("sim: %d/%d frames, %.1f frames/s", done, len(fs), done / max(el, 1e-9))
    boxes.close()
    labels.close()

    write_static(truth, o, tally.n_visible, tally.n_any, tally.max_visibility)
    write_table(truth, "camera_poses", {"frame_id": np.arange(len(fs)), "stamp_ns": fs, **pose_columns(T_cam)})
    T_l = tr.lidar(world.t(world.scan_stamps))
    write_table(truth, "lidar_scans", {"scan_id": np.arange(len(world.scan_stamps), dtype=np.int32),
                                       "stamp_ns": world.scan_stamps, **pose_columns(T_l), "n_points": scan_points})
    write_table(truth, "gnss", {
        "stamp_ns": gnss.stamp_ns, "true_x_m": gnss.true_enu[:, 0], "true_y_m": gnss.true_enu[:, 1],
        "true_z_m": gnss.true_enu[:, 2], "error_e_m": gnss.err_enu[:, 0], "error_n_m": gnss.err_enu[:, 1],
        "error_u_m": gnss.err_enu[:, 2], "status": gnss.status,
        "episode": np.where(gnss.degraded, "degraded", "rtk").tolist()})
    write_seqinfo(truth, params.name, params.camera.fps, len(fs), world.camera.width, world.camera.height)
    write_json(truth, "scene", _scene_doc(world, final_bag, fmt, T_enu_odom, seed))
    fruit_row = o.rows.fruit[o.apples.row_index]
    vio_enu = T_enu_odom[None] @ vio.T
    summary = {
        "preset": params.name, "seed": seed, "frames": len(fs), "lidar_scans": len(world.scan_stamps),
        "gnss_fixes": len(gnss.stamp_ns), "imu_samples": len(imu.stamp_ns),
        "duration_s": float(tr.duration_s), "apples": int(o.apples.n),
        "apples_fruit_rows": int(fruit_row.sum()), "labelled_boxes": int(tally.n_visible.sum()),
        "fused_pose_error": stats.pose_error_stats(T_cam, fused.T),
        "vio_pose_error": stats.pose_error_stats(T_cam, vio_enu),
        "reprojection_true_centres_fused_poses": stats.reprojection_stats(tally.reprojection()),
        "reprojection_dlt_fused_poses": stats.reprojection_stats(tally.dlt_reprojection(fused.T)),
        "visibility": stats.visibility_stats(tally.n_visible, fruit_row),
        "gnss": {"degraded_share": float(gnss.degraded.mean()) if len(gnss.degraded) else 0.0,
                 "horizontal_error_rms_m": float(np.sqrt(np.mean(np.sum(gnss.err_enu[:, :2] ** 2, 1))))
                 if len(gnss.stamp_ns) else 0.0},
        "preview_frame": tally.best_frame,
    }
    write_json(truth, "summary", summary)
    log.info("sim %s: wrote %s and truth in %.1f s", params.name, final_bag, time.perf_counter() - t_start)
    return summary, tally.best_frame
