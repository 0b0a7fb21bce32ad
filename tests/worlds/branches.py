"""Branch cylinders of known axis and radius beside a straight drive, as a semantic map (for the branches tests).

The drive runs along +x (east) at y = 0, z = 0 (the camera centre); cylinders stand 1.2-1.6 m to its left
(+y). Points are sampled uniformly on each cylinder's surface (the map of a row scanned from both sides),
with isotropic Gaussian noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas.semantic import SEMANTIC_POINTS
from schemas.table import TableRef

T0 = 1_741_000_000_000_000_000  # ns


@dataclass(frozen=True)
class Cylinder:
    """Axis from ``start`` to ``end`` [m, ENU], radius [m]."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    radius: float

    @property
    def axis(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))


THREE = (
    Cylinder((1.0, 1.4, -1.2), (1.0, 1.4, -0.4), 0.03),     # a vertical trunk, 60 mm
    Cylinder((2.0, 1.3, -0.6), (2.6, 1.5, -0.3), 0.02),     # an inclined scaffold, 40 mm
    Cylinder((3.2, 1.5, -0.8), (3.8, 1.5, -0.8), 0.012),    # a horizontal branch along the row, 24 mm
)
"""three cylinders of known radius and axis, far enough apart (> 0.5 m) not to touch"""


def surface_points(cyl: Cylinder, per_m2: float, noise_m: float, rng: np.random.Generator) -> np.ndarray:
    """Points ``(n, 3)`` uniform on the cylinder's side at ``per_m2`` points per square metre, plus noise."""
    n = max(int(per_m2 * 2 * np.pi * cyl.radius * cyl.length), 8)
    u = cyl.axis
    a = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    t = rng.uniform(0, cyl.length, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    p = np.asarray(cyl.start) + t[:, None] * u + cyl.radius * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)
    return p + rng.normal(0, noise_m, p.shape)


def world(cylinders=THREE, per_m2: float = 40_000, noise_m: float = 0.002, seed: int = 0) -> np.ndarray:
    """Map points ``(N, 3)`` of the cylinders."""
    rng = np.random.default_rng(seed)
    return np.vstack([surface_points(c, per_m2, noise_m, rng) for c in cylinders])


def drive(length_m: float = 5.0, step_m: float = 0.1) -> pa.Table:
    """A refined-pose table along +x at y = 0, z = 0, 10 poses per second; orientation identity."""
    x = np.arange(-0.5, length_m, step_m)
    n = len(x)
    return pa.table({"frame_id": np.arange(n, dtype=np.int64), "stamp_ns": T0 + np.arange(n, dtype=np.int64) * 100_000_000,
                     "x_m": x, "y_m": np.zeros(n), "z_m": np.zeros(n), "qx": np.zeros(n), "qy": np.zeros(n),
                     "qz": np.zeros(n), "qw": np.ones(n)})


def semantic_map(xyz: np.ndarray, path: Path, class_id: np.ndarray | None = None) -> TableRef:
    """``xyz`` written as a SEMANTIC_POINTS table (class -1 unlabelled unless given) at ``path``."""
    n = len(xyz)
    cls = np.full(n, -1, np.int8) if class_id is None else np.asarray(class_id, np.int8)
    zi, zf = np.zeros(n, np.int32), np.zeros(n, np.float32)
    cols = {"x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2], "class_id": cls, "logodds_wood": zf,
            "logodds_leaf": zf, "logodds_fruit": zf, "n_observations": zi, "n_raw": np.ones(n, np.int32),
            "scan_id": zi, "point_index": np.arange(n, dtype=np.int32)}
    cols.update({name: cls for name in SEMANTIC_POINTS.names if name.startswith("class_") and name != "class_id"})
    pq.write_table(SEMANTIC_POINTS.table(cols), path)
    return TableRef(str(path), SEMANTIC_POINTS)


def grid_of_cylinders(n: int = 12, seed: int = 0) -> tuple[Cylinder, ...]:
    """``n`` cylinders 20-60 mm across and 0.4-0.6 m long, axes in random directions, one per 0.7 m cell of a
    row 1.2-1.9 m left of the drive (so that no two touch)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        centre = np.array([0.35 + 0.7 * (k % 6), 1.55, -1.0 + 0.7 * (k // 6)])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        half = rng.uniform(0.2, 0.3) * u
        out.append(Cylinder(tuple(centre - half), tuple(centre + half), float(rng.uniform(0.010, 0.030))))
    return tuple(out)


def occlude(xyz: np.ndarray, fraction: float, hole_m: float, seed: int = 0) -> np.ndarray:
    """``xyz`` with leaf-sized holes: balls of radius ``hole_m`` around random points removed until at least
    ``fraction`` of the points are gone (structured loss: whole stretches of a branch disappear)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    keep = np.ones(len(xyz), bool)
    tree = cKDTree(xyz)
    while 1 - keep.mean() < fraction:
        centre = xyz[rng.choice(np.flatnonzero(keep))]
        keep[tree.query_ball_point(centre, hole_m)] = False
    return xyz[keep]
