"""A block of point-cloud trees and a serpentine drive through it, as the placerec stage's input tables.

Rows of trees run along east at ``ROW_SPACING_M``; each tree is a trunk column plus an irregular crown
of points, drawn once per world seed (the block). A drive (its own seed: sensor noise and dropout)
passes down a corridor heading east, U-turns, and comes back up the next corridor heading west, or the
reverse (``reverse=True``). Every 0.1 s a scan keeps the block's points within ``RANGE_M`` of the sensor,
with dropout and range noise, in the sensor frame (x along travel). Poses are camera centres in ENU
(the sensor's position; the stage only uses positions).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from schemas import georef as gs
from schemas import sensors
from schemas.table import TableRef
from schemas.types import matrix_to_quat

ROW_SPACING_M = 3.5
TREE_SPACING_M = 1.0
ROW_LENGTH_M = 24.0
RANGE_M = 18.0
SPEED_M_S = 1.4
RATE_HZ = 10.0
START_NS = 1_741_975_200_000_000_000


def block(seed: int, rows: int = 4) -> np.ndarray:
    """Points ``(N, 3)`` of every tree of the block [m, ENU]."""
    rng = np.random.default_rng(seed)
    pts = []
    for r in range(rows):
        for j in range(int(ROW_LENGTH_M / TREE_SPACING_M) + 1):
            base = np.array([j * TREE_SPACING_M + rng.normal(0, 0.05), r * ROW_SPACING_M + rng.normal(0, 0.05)])
            h = rng.uniform(1.8, 3.2)
            trunk = np.column_stack([np.full(30, base[0]), np.full(30, base[1]), np.linspace(0, h, 30)])
            crown = rng.normal(0, [rng.uniform(0.2, 0.6), 0.35, rng.uniform(0.3, 0.7)], (160, 3))
            crown += [base[0], base[1], rng.uniform(1.2, h)]
            pts += [trunk, crown]
    return np.concatenate(pts)


@dataclass(frozen=True)
class Drive:
    stamp_ns: np.ndarray
    xyz: np.ndarray
    """sensor positions [m, ENU]"""
    heading: np.ndarray
    """[rad], counter-clockwise from east"""
    corridor: np.ndarray
    """corridor index of each sample (0: between rows 0 and 1, ...), -1 in the turn"""


def drive(corridors: tuple[int, int] = (0, 1), reverse: bool = False, step_m: float = SPEED_M_S / RATE_HZ) -> Drive:
    """Down corridor ``a`` heading east, a U-turn, back up corridor ``b`` heading west (``reverse``: backwards)."""
    a, b = corridors
    ya, yb = (a + 0.5) * ROW_SPACING_M, (b + 0.5) * ROW_SPACING_M
    x0, x1 = -2.0, ROW_LENGTH_M + 2.0
    leg = np.arange(x0, x1, step_m)
    rho = (yb - ya) / 2
    arc = np.arange(0, np.pi * rho, step_m) / rho
    xy = np.concatenate([np.column_stack([leg, np.full(len(leg), ya)]),
                         np.column_stack([x1 + rho * np.sin(arc), (ya + yb) / 2 - rho * np.cos(arc)]),
                         np.column_stack([leg[::-1], np.full(len(leg), yb)])])
    corr = np.concatenate([np.full(len(leg), a), np.full(len(arc), -1), np.full(len(leg), b)])
    if reverse:
        xy, corr = xy[::-1], corr[::-1]
    d = np.gradient(xy, axis=0)
    n = len(xy)
    return Drive(stamp_ns=START_NS + np.round(np.arange(n) * 1e9 / RATE_HZ).astype(np.int64),
                 xyz=np.column_stack([xy, np.full(n, 1.9)]), heading=np.arctan2(d[:, 1], d[:, 0]), corridor=corr)


def scans(points: np.ndarray, d: Drive, seed: int, dropout: float = 0.15,
          noise_m: float = 0.02) -> list[np.ndarray]:
    """Each sample's scan: block points within range, thinned and noisy, in the sensor frame."""
    rng = np.random.default_rng(seed)
    out = []
    for p, h in zip(d.xyz, d.heading):
        rel = points - p
        near = rel[np.hypot(rel[:, 0], rel[:, 1]) < RANGE_M]
        near = near[rng.random(len(near)) >= dropout]
        near = near + rng.normal(0, noise_m, near.shape)
        c, s = np.cos(h), np.sin(h)
        out.append(np.column_stack([c * near[:, 0] + s * near[:, 1], -s * near[:, 0] + c * near[:, 1],
                                    near[:, 2]]).astype(np.float32))
    return out


def lidar_table(path: Path, d: Drive, clouds: list[np.ndarray], scans_per_group: int = 16) -> TableRef:
    """The scans as the ingest stage's ``lidar`` Parquet (whole scans per row group), as a TableRef."""
    sid = np.concatenate([np.full(len(c), i, np.int32) for i, c in enumerate(clouds)] + [np.zeros(0, np.int32)])
    xyz = np.concatenate(clouds) if clouds else np.zeros((0, 3), np.float32)
    t = sensors.LIDAR.table({"scan_id": sid, "stamp_ns": d.stamp_ns[sid] if len(sid) else np.zeros(0, np.int64),
                             "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2],
                             "intensity": np.full(len(sid), np.nan, np.float32)})
    sizes = [len(c) for c in clouds]
    rows_per_group = max(1, sum(sizes[:scans_per_group]))
    pq.write_table(t, path, row_group_size=rows_per_group)
    return TableRef(str(path), sensors.LIDAR)


def poses_table(d: Drive):
    """``poses_enu`` of the drive: camera centres at every scan stamp (orientation: the heading)."""
    n = len(d.stamp_ns)
    c, s = np.cos(d.heading), np.sin(d.heading)
    R = np.zeros((n, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    q = matrix_to_quat(R)
    cols = {"stamp_ns": d.stamp_ns, "x_m": d.xyz[:, 0], "y_m": d.xyz[:, 1], "z_m": d.xyz[:, 2],
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]}
    return gs.POSES_ENU.table(cols)
