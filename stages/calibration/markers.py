"""The board's pose in the camera frame: ArUco markers detected in the image, then PnP on their corners.

The paper averages one pose per marker; here one PnP over every detected corner of the board (IPPE for the
start, Levenberg-Marquardt refinement), which weighs all corners by their pixel error at once.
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
    used = [(i, c) for i, c in zip(ids, corners) if i in known]
    if len(used) < min_markers:
        raise BoardNotFoundError(f"{source}: {len(used)} of the board's markers found (ids "
                                 f"{sorted(known)}, dictionary {board.marker_dictionary}); at least {min_markers} "
                                 f"needed for the camera pose")
    obj = np.concatenate([board.marker_corners(known[i]) for i, _ in used])
    img = np.concatenate([c.reshape(4, 2) for _, c in used]).astype(np.float64)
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
