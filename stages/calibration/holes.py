"""Hole centres of the board in a LiDAR scan, each identified with a hole of the board's layout.

In the board's plane (coordinates of :class:`BoardPlane`) two kinds of rays are seen: returns from the board
(material) and returns from behind it whose rays crossed the plane inside the board's outline (they passed
through a hole). Each edge of a hole lies between a material return and the neighbouring through-ray on the
same scan line, so the midpoint of every such (material, through) pair of neighbours is an edge sample with
a symmetric error of at most half a firing step; fitting the edge samples themselves would bias the circles by
half a step. Circles of the known radius are then found one after another by RANSAC, and the found centres are
matched to the board's holes by the assignment whose 2D rigid fit to the layout is best (the default layout
has no proper in-plane symmetry, so the match is unique).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from stages.calibration.board import BoardSpec
from stages.calibration.circles import ransac_circle
from stages.calibration.config import CalibrationConfig
from stages.calibration.errors import BoardNotFoundError
from stages.calibration.plane import BoardPlane
from stages.calibration.rigid import kabsch

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ScanHoles:
    """The holes found in one scan."""

    centres: np.ndarray
    """``(k, 3)`` hole centres in the LiDAR frame [m]"""
    hole_ids: np.ndarray
    """``(k,)`` index of each into ``BoardSpec.holes_m``"""
    layout_rms_m: float
    """RMS distance of the found centres from the board's layout after a 2D rigid fit [m]"""
    edge_samples: int
    """edge samples used by the circles [count]"""


def edge_samples(plane: BoardPlane, xyz: np.ndarray, through_margin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Edge samples ``(S, 2)`` of the holes and the board's material points ``(M, 2)``, in-plane [m]."""
    mat = plane.onto_plane(xyz[plane.board_idx])
    mat = mat[np.all(np.isfinite(mat), axis=1)]
    through = plane.onto_plane(xyz[plane.signed_distance(xyz) < -through_margin_m])
    through = through[np.all(np.isfinite(through), axis=1)]
    if len(mat) < 10 or len(through) == 0:
        return np.empty((0, 2)), mat
    through = through[Delaunay(mat).find_simplex(through) >= 0]  # inside the board's outline: through a hole
    if len(through) == 0:
        return np.empty((0, 2)), mat
    step = float(np.median(cKDTree(mat).query(mat, k=2)[0][:, 1]))  # firing step along a scan line
    # both ends of a chord through a hole: each through-ray's nearest board return, and each board return's
    # nearest through-ray (a short chord near a hole's top has one through-ray for its two edges)
    d_tm, i_tm = cKDTree(mat).query(through, k=1)
    d_mt, i_mt = cKDTree(through).query(mat, k=1)
    pairs = np.concatenate([np.column_stack([np.arange(len(through)), i_tm])[d_tm < 2.5 * step],
                            np.column_stack([i_mt, np.arange(len(mat))])[d_mt < 2.5 * step]])
    pairs = np.unique(pairs, axis=0)
    return (through[pairs[:, 0]] + mat[pairs[:, 1]]) / 2, mat


def find_holes(plane: BoardPlane, xyz: np.ndarray, board: BoardSpec, cfg: CalibrationConfig,
               rng: np.random.Generator, *, source: str) -> ScanHoles:
    """The board's holes in the scan ``xyz (N, 3)`` whose board plane is ``plane``; raises BoardNotFoundError
    when fewer than ``cfg.min_holes`` are found or they do not fit the board's layout in exactly one way.

    The centres returned are those of the board's layout placed by one in-plane rigid fit (3 parameters) to the
    edge samples of every found hole: the holes share the fit, which halves the scatter of a lone circle's.
    """
    samples, mat = edge_samples(plane, xyz, cfg.through_margin_m)
    centres, members = [], []
    left = samples
    for _ in range(len(board.holes_m)):
        fit = ransac_circle(left, board.hole_radius_m, cfg.circle_tolerance_m, cfg.circle_iterations, rng,
                            forbidden=mat)
        if fit is None or fit.inliers.sum() < cfg.min_edge_samples:
            break
        centres.append(fit.centre)
        members.append(left[fit.inliers])
        left = left[~fit.inliers]
    if len(centres) < cfg.min_holes:
        raise BoardNotFoundError(f"{source}: {len(centres)} of the board's {len(board.holes_m)} holes found in the "
                                 f"scan ({len(samples)} edge samples; radius {board.hole_radius_m} m); at least "
                                 f"{cfg.min_holes} needed")
    layout = np.asarray(board.holes_m, float)
    ids, rms, second = match_layout(np.array(centres), layout)
    if rms > cfg.max_layout_rms_m or second <= cfg.max_layout_rms_m:
        raise BoardNotFoundError(f"{source}: the {len(centres)} holes found in the scan match the board's layout "
                                 f"{'ambiguously' if rms <= cfg.max_layout_rms_m else 'nowhere'} (best RMS "
                                 f"{rms:.3f} m, next {second:.3f} m; bound {cfg.max_layout_rms_m} m)")
    R2, t2 = fit_layout(members, layout[ids], board.hole_radius_m, kabsch(layout[ids], np.array(centres)))
    placed = layout[ids] @ R2.T + t2
    return ScanHoles(centres=plane.to_3d(placed), hole_ids=ids, layout_rms_m=rms,
                     edge_samples=int(sum(len(m) for m in members)))


def fit_layout(members: list[np.ndarray], holes: np.ndarray, radius: float, start, iterations: int = 20):
    """In-plane rotation ``(2, 2)`` and translation ``(2,)`` placing the board's ``holes (k, 2)`` so that the
    edge samples ``members[i] (S_i, 2)`` of hole i lie at ``radius`` from its centre (Gauss-Newton on the angle
    and the translation, from the rigid fit ``start``)."""
    p = np.concatenate(members)
    h = np.concatenate([np.repeat(holes[i][None], len(m), axis=0) for i, m in enumerate(members)])
    theta, t = float(np.arctan2(start.R[1, 0], start.R[0, 0])), start.t.astype(float).copy()
    for _ in range(iterations):
        c, s = np.cos(theta), np.sin(theta)
        Rh = h @ np.array([[c, -s], [s, c]]).T
        v = p - (Rh + t)
        dist = np.maximum(np.linalg.norm(v, axis=1), 1e-12)
        u = v / dist[:, None]
        J = np.column_stack([-(u[:, 0] * -Rh[:, 1] + u[:, 1] * Rh[:, 0]), -u[:, 0], -u[:, 1]])
        step, *_ = np.linalg.lstsq(J, -(dist - radius), rcond=None)
        theta += step[0]
        t += step[1:]
        if np.linalg.norm(step) < 1e-10:
            break
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]]), t


def match_layout(found: np.ndarray, layout: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The board hole index of each ``found`` centre ``(k, 2)``: the injective assignment into ``layout (H, 2)``
    whose 2D rigid fit (layout -> found) has the smallest RMS; that RMS and the next best assignment's [m]."""
    scored = sorted((kabsch(layout[list(perm)], found).rms, perm)
                    for perm in itertools.permutations(range(len(layout)), len(found)))
    second = scored[1][0] if len(scored) > 1 else np.inf
    return np.array(scored[0][1], int), float(scored[0][0]), float(second)
