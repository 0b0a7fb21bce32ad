"""Ground removal for LiDAR maps: the Cloth Simulation Filter, and a single-plane baseline to measure it by.

CSF (Zhang et al. 2016, the ``cloth-simulation-filter`` package) turns the cloud upside down and drops a
cloth of ``cloth_resolution_m`` onto it; points within ``class_threshold_m`` of the settled cloth are
ground. It follows rolling terrain, which a single plane cannot. The baseline is one plane fitted by RANSAC
(Open3D ``segment_plane``): points within ``distance_m`` of it are ground. Both take ENU points (z up).
"""

from __future__ import annotations

import logging
import os
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from stages.config import StageConfig

log = logging.getLogger(__name__)


class CsfConfig(StageConfig):
    """Parameters of the Cloth Simulation Filter (the package's defaults unless noted)."""

    cloth_resolution_m: float = 0.5
    """grid spacing of the cloth [m] (package default 1.0; 0.5 follows the row-scale terrain of an orchard)"""
    rigidness: int = 3
    """cloth rigidness: 1 steep slopes, 2 terraces, 3 flat ground [-]"""
    class_threshold_m: float = 0.15
    """a point within this height of the cloth is ground [m] (package default 0.5 would take trunk bases)"""
    time_step: float = 0.65
    """cloth simulation time step [-]"""
    iterations: int = 500
    """maximum cloth simulation iterations [-]"""
    slope_smooth: bool = True
    """post-process steep slopes [-]"""


@contextmanager
def _quiet_stdout():
    """The CSF extension prints its progress to the process's stdout; library code keeps stdout clean."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@contextmanager
def _one_openmp_thread():
    """Run the CSF extension's OpenMP loops on one thread, in this thread only.

    Its cloth settles differently on 1 and 2 threads (the demo's map: other ground masks), so the ground and
    every stage after it would depend on the machine's core count and on Dask's one-thread workers. Every
    OpenMP runtime in the process is pinned (threadpoolctl calls ``omp_set_num_threads``, which sets the
    calling thread's setting), not only the libgomp the CSF wheel vendors: once torch is imported (the
    detector's training, the branch mixer), its libgomp is loaded globally and the extension's GOMP calls bind
    to it, so pinning the wheel's own copy alone left the cloth on two threads (another ground on the tiny run).
    The previous settings are restored after.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="openmp"):
        yield


def csf_ground(xyz: np.ndarray, config: CsfConfig) -> np.ndarray:
    """Boolean ground mask ``(N,)`` of ENU points ``xyz (N, 3)`` [m] by the Cloth Simulation Filter."""
    import CSF

    xyz = np.asarray(xyz, np.float64)
    mask = np.zeros(len(xyz), bool)
    if len(xyz) < 3:
        return mask
    csf = CSF.CSF()
    p = csf.params
    p.bSloopSmooth = bool(config.slope_smooth)
    p.cloth_resolution = float(config.cloth_resolution_m)
    p.rigidness = int(config.rigidness)
    p.class_threshold = float(config.class_threshold_m)
    p.time_step = float(config.time_step)
    p.interations = int(config.iterations)
    # the package centres nothing itself: subtracting the mean keeps float32 internals precise
    csf.setPointCloud(xyz - xyz.mean(0))
    ground, off = CSF.VecInt(), CSF.VecInt()
    with _quiet_stdout(), _one_openmp_thread():
        csf.do_filtering(ground, off, False)
    mask[np.asarray(ground, np.int64)] = True
    return mask


@dataclass(frozen=True)
class Plane:
    """A plane ``n . x + d = 0`` with unit normal ``n (3,)`` pointing up."""

    normal: np.ndarray
    d: float

    def distance(self, xyz: np.ndarray) -> np.ndarray:
        """Signed distance [m] of points ``(N, 3)`` above the plane."""
        return np.asarray(xyz, np.float64) @ self.normal + self.d


def fit_plane(xyz: np.ndarray) -> Plane:
    """Least-squares plane through points ``(N >= 3, 3)`` (smallest principal axis as the normal)."""
    xyz = np.asarray(xyz, np.float64)
    c = xyz.mean(0)
    n = np.linalg.svd(xyz - c, full_matrices=False)[2][-1]
    n = n if n[2] >= 0 else -n
    return Plane(n, float(-n @ c))


def plane_ground(xyz: np.ndarray, distance_m: float, iterations: int = 200, sample: int = 50_000,
                 seed: int = 0) -> tuple[np.ndarray, Plane]:
    """The baseline: ground mask ``(N,)`` of points within ``distance_m`` [m] of one RANSAC plane, and the plane
    refitted to those points. Hypotheses are scored on a random ``sample`` of the points (the inlier share of a
    50,000-point sample is within 0.5 % of the whole cloud's at 95 % confidence), then every point is classified."""
    xyz = np.asarray(xyz, np.float64)
    if len(xyz) < 3:
        return np.zeros(len(xyz), bool), Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    rng = np.random.default_rng(seed)
    s = xyz[rng.choice(len(xyz), min(sample, len(xyz)), replace=False)]
    tri = s[rng.integers(0, len(s), (iterations, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n = n[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", n, tri[ok, 0])
    score = (np.abs(s @ n.T + d) <= distance_m).sum(0)
    best = int(np.argmax(score))
    mask = np.abs(xyz @ n[best] + d[best]) <= distance_m
    plane = fit_plane(xyz[mask]) if mask.sum() >= 3 else Plane(n[best], float(d[best]))
    return np.abs(plane.distance(xyz)) <= distance_m, plane


def ground_residual_m(xyz: np.ndarray, ground: np.ndarray) -> float:
    """RMS distance [m] of the ground points to the least-squares plane through them (NaN under 3 points)."""
    g = np.asarray(xyz, np.float64)[np.asarray(ground, bool)]
    if len(g) < 3:
        return float("nan")
    return float(np.sqrt(np.mean(fit_plane(g).distance(g) ** 2)))
