"""LiDAR-only recordings: the twin's scans at keyframes, with their true poses and corridors, no camera, no bag.

Training and evaluating place recognition needs many traversals of many orchards but only the LiDAR; ray
casting one scan costs a few milliseconds, while rendering the camera frames of the same stretch of drive
costs minutes. :func:`keyframe_scans` builds the same world as :func:`sim.generate` (same orchard seed,
recording seed and date) and casts only the scans taken every ``spacing_m`` of travel, with the same
per-scan noise streams as the bag's scans.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from sim.lidar import Lidar
from sim.params import SimParams
from sim.scene import Scene
from sim.world import build_world

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KeyframeScans:
    """Scans at keyframes of one recording (truth: every pose is the true one)."""

    scan_id: np.ndarray
    """index of the scan in the recording (the bag's scan order) [-]"""
    stamp_ns: np.ndarray
    """scan stamps [ns]"""
    T_world_lidar: np.ndarray
    """``(K, 4, 4)`` true LiDAR-to-ENU poses"""
    corridor: np.ndarray
    """scanned corridor: 2 * fruit row index + 0 (the corridor below the row) or 1 (above it); -1 in turns"""
    points: list[np.ndarray]
    """per keyframe ``(N, 3)`` float32 returns in the LiDAR frame [m]"""


def keyframe_scans(params: SimParams, seed: int, spacing_m: float = 0.5) -> KeyframeScans:
    """The scans of the recording ``(params, seed)`` taken every ``spacing_m`` of travel (the first included)."""
    world = build_world(params, seed)
    tr = world.traj
    t = world.t(world.scan_stamps)
    T = tr.lidar(t)
    xy = T[:, :2, 3]
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    keep = _every(travel, spacing_m)
    lidar = Lidar(Scene(world.orchard), world.orchard, params.lidar, world.recording_seed)
    pts = [lidar.scan(T[i], int(i)).xyz for i in keep]
    _, v = world.orchard.frame.from_enu(xy[keep, 0], xy[keep, 1])
    log.info("lidar-only %s seed %d (recording %d, day %g): %d keyframe scans over %.0f m", params.name, seed,
             world.recording_seed, params.recording.days_after, len(keep), travel[-1])
    return KeyframeScans(scan_id=keep.astype(np.int64), stamp_ns=world.scan_stamps[keep], T_world_lidar=T[keep],
                         corridor=_corridor(world, t[keep], v), points=pts)


def _every(travel: np.ndarray, spacing_m: float) -> np.ndarray:
    """Indices where the travelled distance first passes each multiple of ``spacing_m``."""
    marks = np.floor(travel / spacing_m).astype(np.int64)
    return np.flatnonzero(np.concatenate([[True], np.diff(marks) > 0]))


def _corridor(world, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Corridor of each keyframe: below (0) or above (1) its scanned fruit row, ``2 * row + side``; -1 in turns."""
    row = world.traj.scanned_row(t)
    side = (v > world.orchard.rows.v_m[np.maximum(row, 0)]).astype(np.int64)
    return np.where(row >= 0, 2 * row + side, -1)


LATER_DATE = {"days_after": 30.0, "start_at_far_end": True, "reverse_rows": True}
"""the second date of a twin pair: a month later (fruit grown, some dropped, a sparser canopy), driven backwards"""
RECORDING_SEED_OFFSET = 500_000
"""the later date's recording seed is the orchard seed plus this (other drive wander, other sensor noise)"""


def twin_dates(params: SimParams, seed: int, spacing_m: float = 0.5) -> tuple[KeyframeScans, KeyframeScans]:
    """Keyframe scans of orchard ``seed`` on its first date and on :data:`LATER_DATE`."""
    from sim.presets import with_recording

    later = with_recording(params, seed=seed + RECORDING_SEED_OFFSET, **LATER_DATE)
    return keyframe_scans(params, seed, spacing_m), keyframe_scans(later, seed, spacing_m)


def save_scans(k: KeyframeScans, path) -> None:
    """Write ``k`` as one ``.npz`` (points concatenated with their offsets)."""
    from pathlib import Path

    sizes = np.array([len(p) for p in k.points], np.int64)
    tmp = Path(path).with_suffix(".tmp.npz")
    np.savez(tmp, scan_id=k.scan_id, stamp_ns=k.stamp_ns, T=k.T_world_lidar, corridor=k.corridor, sizes=sizes,
             xyz=np.concatenate(k.points) if k.points else np.zeros((0, 3), np.float32))
    tmp.replace(path)


def load_scans(path) -> KeyframeScans:
    z = np.load(path)
    cuts = np.cumsum(z["sizes"])[:-1]
    return KeyframeScans(scan_id=z["scan_id"], stamp_ns=z["stamp_ns"], T_world_lidar=z["T"], corridor=z["corridor"],
                         points=list(np.split(z["xyz"], cuts)) if len(z["sizes"]) else [])


def cached_twin_dates(params: SimParams, seed: int, cache_dir, spacing_m: float = 0.5):
    """:func:`twin_dates`, kept in ``cache_dir`` as ``<preset>_<seed>_<spacing>m_{first,later}.npz`` (None: no
    cache); a file missing is made, a file present is read."""
    from pathlib import Path

    from sim.presets import with_recording

    if cache_dir is None:
        return twin_dates(params, seed, spacing_m)
    d = Path(cache_dir)
    d.mkdir(parents=True, exist_ok=True)
    files = [d / f"{params.name}_{seed}_{spacing_m:g}m_{w}.npz" for w in ("first", "later")]
    later = with_recording(params, seed=seed + RECORDING_SEED_OFFSET, **LATER_DATE)
    out = []
    for f, p in zip(files, (params, later)):
        if not f.is_file():
            save_scans(keyframe_scans(p, seed, spacing_m), f)
        out.append(load_scans(f))
    return tuple(out)
