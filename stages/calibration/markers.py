"""The board's pose in the camera frame: ArUco markers detected in the image, then PnP on their corners.

The paper averages one pose per marker; here one PnP over every detected corner of the board (IPPE for the
start, Levenberg-Marquardt refinement), which weighs all corners by their pixel error at once.

Corners: ArUco's sub-pixel refinement looks for a saddle point in a small window, and a marker's outer corner
is an L-shaped corner next to its inner bits; at 20-30 px per marker that pulls every corner inwards (markers
about 2 % too small on the twin's images, which PnP turns into a depth error of a few mm). Each corner is
therefore taken again as the intersection of two straight lines fitted to the 50 % crossings of the marker's
outer edges (black border against the white board), which a blurred or anti-aliased edge leaves in place.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.calibration.board import BoardSpec
from stages.calibration.errors import BoardNotFoundError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the camera and its distortion (OpenCV's model; zeros for a rectified image)."""

    K: np.ndarray
    """``(3, 3)`` camera matrix [px]"""
    dist: np.ndarray
    """OpenCV distortion coefficients (k1, k2, p1, p2[, k3...]) [-]"""


@dataclass(frozen=True)
class BoardPose:
    """The board's pose in the camera's optical frame from one image."""

    T_camera_board: np.ndarray
    """``(4, 4)``: a board-frame point into the camera optical frame [m]"""
    marker_ids: tuple[int, ...]
    """markers detected and used"""
    rms_px: float
    """RMS reprojection error of the used corners [px]"""


def detect_board_pose(image: np.ndarray, board: BoardSpec, intr: Intrinsics, *, min_markers: int,
                      source: Path | str = "image") -> BoardPose:
    """Pose of ``board`` in the camera frame from ``image`` (grey or BGR, uint8).

    Raises :class:`BoardNotFoundError` naming ``source`` when fewer than ``min_markers`` of the board's
    markers are found.
    """
    import cv2

    corners, ids = _detect(image, board)
    known = {m.id: m for m in board.markers}
    counts = {i: ids.count(i) for i in ids}
    used = [(i, c) for i, c in zip(ids, corners) if i in known and counts[i] == 1]  # an id seen twice is unsure
    if len(used) < min_markers:
        raise BoardNotFoundError(f"{source}: {len(used)} of the board's markers found (ids "
                                 f"{sorted(known)}, dictionary {board.marker_dictionary}); at least {min_markers} "
                                 f"needed for the camera pose")
    obj = np.concatenate([board.marker_corners(known[i]) for i, _ in used])
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    rectified = not np.any(intr.dist)  # straight edges stay straight only without lens distortion
    img = np.concatenate([edge_corners(grey, c.reshape(4, 2)) if rectified else c.reshape(4, 2)
                          for _, c in used]).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, intr.K, intr.dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise BoardNotFoundError(f"{source}: PnP found no board pose from {len(used)} markers")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, intr.K, intr.dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, intr.K, intr.dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    log.debug("%s: markers %s, PnP rms %.3f px", source, [i for i, _ in used], rms)
    return BoardPose(T_camera_board=T, marker_ids=tuple(int(i) for i, _ in used), rms_px=rms)


def edge_corners(grey: np.ndarray, quad: np.ndarray, max_shift_px: float = 1.5) -> np.ndarray:
    """The four corners ``(4, 2)`` of a marker as intersections of lines fitted to its outer edges.

    ``quad`` is the detector's estimate in ArUco order. Along the middle 60 % of each side, intensity profiles
    across the edge (from half a border cell inside to 2.5 px outside) give the 50 % crossing between the black
    border and the white surround; a total-least-squares line goes through them. A corner that would move more
    than ``max_shift_px`` (a side too short or too blurred) keeps the detector's estimate [px].
    """
    import cv2

    quad = np.asarray(quad, float)
    centre = quad.mean(axis=0)
    side_px = float(np.mean(np.linalg.norm(np.roll(quad, -1, axis=0) - quad, axis=1)))
    inner = min(2.0, 0.4 * side_px / 6)  # stay inside the black border cell (a 4x4 marker is 6 cells wide)
    offs = np.arange(-inner, 2.5 + 1e-9, 0.25)
    g = grey.astype(np.float32)
    lines = []
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([-d[1], d[0]])
        n = n if n @ (a - centre) > 0 else -n  # outwards
        pts = a + np.linspace(0.2, 0.8, max(int(np.linalg.norm(b - a)), 5))[:, None] * (b - a)
        xy = (pts[:, None, :] + offs[None, :, None] * n).astype(np.float32)
        prof = cv2.remap(g, xy[..., 0], xy[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        lo, hi = prof.min(axis=1), prof.max(axis=1)
        mid = (lo + hi) / 2
        k = np.argmax(prof >= mid[:, None], axis=1)
        ok = (k > 0) & (hi - lo > 30)
        if ok.sum() < 3:
            return quad
        p0, p1 = prof[ok, k[ok] - 1], prof[ok, k[ok]]
        s = offs[k[ok] - 1] + (mid[ok] - p0) / np.maximum(p1 - p0, 1e-6) * (offs[1] - offs[0])
        e = pts[ok] + s[:, None] * n
        c = e.mean(axis=0)
        lines.append((c, np.linalg.svd(e - c, full_matrices=False)[2][0]))
    out = quad.copy()
    for i in range(4):
        (c1, d1), (c2, d2) = lines[i - 1], lines[i]  # corner i joins side i-1 (into it) and side i (out of it)
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-6:
            continue
        s1, _ = np.linalg.solve(A, c2 - c1)
        p = c1 + s1 * d1
        if np.linalg.norm(p - quad[i]) <= max_shift_px:
            out[i] = p
    return out


def _detect(image: np.ndarray, board: BoardSpec) -> tuple[list[np.ndarray], list[int]]:
    """Marker corners ``[(1, 4, 2)]`` (sub-pixel refined) and ids found in ``image``."""
    import cv2

    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(board.aruco_dictionary(), params)
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return [], []
    return list(corners), [int(i) for i in ids.ravel()]
