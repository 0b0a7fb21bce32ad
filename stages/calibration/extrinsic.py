"""``T_camera_lidar`` from every view of the board: hole centres seen by both sensors, one Kabsch fit.

For each view the camera sees the board's pose (PnP on the markers), so the board's hole centres are known
in the camera frame; the LiDAR sees the same centres in its scan (plane, edges, circles). All views' pairs of
centres go into one least-squares rigid fit (paper 004, Eq. 3): ``p_cam = R @ p_lidar + t``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stages.calibration.board import BoardSpec
from stages.calibration.config import CalibrationConfig
from stages.calibration.errors import BoardNotFoundError, CalibrationFitError
from stages.calibration.folder import View, read_image, read_scan
from stages.calibration.holes import find_holes
from stages.calibration.markers import Intrinsics, detect_board_pose
from stages.calibration.plane import find_board_plane
from stages.calibration.rigid import kabsch

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ViewResult:
    """What one view contributed."""

    name: str
    marker_ids: tuple[int, ...]
    pnp_rms_px: float
    """RMS reprojection error of the marker corners [px]"""
    hole_ids: tuple[int, ...]
    layout_rms_m: float
    """fit of the scan's hole centres to the board's layout [m]"""
    centres_lidar: np.ndarray = field(repr=False)
    """``(k, 3)`` hole centres in the LiDAR frame [m]"""
    centres_camera: np.ndarray = field(repr=False)
    """``(k, 3)`` the same holes in the camera frame, from the PnP pose [m]"""


@dataclass(frozen=True)
class Extrinsic:
    """``T_camera_lidar``: ``p_cam = R @ p_lidar + t`` (camera optical frame: x right, y down, z forward)."""

    R: np.ndarray
    """``(3, 3)`` rotation LiDAR -> camera"""
    t: np.ndarray
    """``(3,)`` translation: the LiDAR's origin in the camera frame [m]"""
    views: tuple[ViewResult, ...]
    residuals_m: np.ndarray
    """``(P,)`` distance of every hole pair after the fit, views in order [m]"""
    skipped: tuple[str, ...] = ()
    """one line per view left out (with --skip-bad-views)"""

    @property
    def T(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t
        return T


def calibrate_view(view: View, board: BoardSpec, intr: Intrinsics, cfg: CalibrationConfig,
                   rng: np.random.Generator) -> ViewResult:
    """The hole pairs of one view; raises BoardNotFoundError naming the image or the scan that failed."""
    pose = detect_board_pose(read_image(view.image), board, intr, min_markers=cfg.min_markers, source=view.image)
    xyz = read_scan(view.scan)
    plane = find_board_plane(xyz, board, cfg, rng, source=str(view.scan))
    holes = find_holes(plane, xyz, board, cfg, rng, source=str(view.scan))
    B = board.holes_3d()[holes.hole_ids]
    cam = B @ pose.T_camera_board[:3, :3].T + pose.T_camera_board[:3, 3]
    log.info("%s: markers %s (PnP %.2f px), holes %s (layout RMS %.1f mm)", view.name, list(pose.marker_ids),
             pose.rms_px, holes.hole_ids.tolist(), 1e3 * holes.layout_rms_m)
    return ViewResult(name=view.name, marker_ids=pose.marker_ids, pnp_rms_px=pose.rms_px,
                      hole_ids=tuple(int(i) for i in holes.hole_ids), layout_rms_m=holes.layout_rms_m,
                      centres_lidar=holes.centres, centres_camera=cam)


def calibrate(views: list[View], board: BoardSpec, intr: Intrinsics, cfg: CalibrationConfig,
              *, skip_bad_views: bool = False) -> Extrinsic:
    """``T_camera_lidar`` from ``views``. A view whose markers or holes are not found raises
    BoardNotFoundError, or with ``skip_bad_views`` is left out with a warning."""
    rng = np.random.default_rng(cfg.seed)
    done: list[ViewResult] = []
    skipped: list[str] = []
    for v in views:
        try:
            done.append(calibrate_view(v, board, intr, cfg, rng))
        except BoardNotFoundError as exc:
            if not skip_bad_views:
                raise
            log.warning("left out: %s", exc)
            skipped.append(str(exc))
    lidar = np.concatenate([v.centres_lidar for v in done]) if done else np.empty((0, 3))
    cam = np.concatenate([v.centres_camera for v in done]) if done else np.empty((0, 3))
    if len(lidar) < 3:
        raise CalibrationFitError(f"{views[0].image.parent if views else 'calibration'}: {len(lidar)} hole pairs "
                                  f"from {len(done)} views; at least 3 needed for the extrinsic")
    fit = kabsch(lidar, cam)
    return Extrinsic(R=fit.R, t=fit.t, views=tuple(done), residuals_m=fit.residuals, skipped=tuple(skipped))


def extrinsic_document(ext: Extrinsic, board: BoardSpec) -> dict:
    """The YAML document of ``ext``: ``translation_m`` and ``rotation_quat_xyzw`` (what readers use) and the
    residuals per view."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(ext.R).as_quat()  # x, y, z, w
    per_view, k = [], 0
    for v in ext.views:
        n = len(v.hole_ids)
        r = ext.residuals_m[k:k + n]
        k += n
        per_view.append({"name": v.name, "markers": list(v.marker_ids), "pnp_rms_px": round(v.pnp_rms_px, 4),
                         "holes": list(v.hole_ids), "layout_rms_m": round(v.layout_rms_m, 5),
                         "residual_rms_m": round(float(np.sqrt(np.mean(r ** 2))), 5)})
    return {
        "translation_m": [float(x) for x in ext.t],
        "rotation_quat_xyzw": [float(x) for x in q],
        "convention": "T_camera_lidar: p_camera = R p_lidar + t; camera optical frame x right, y down, z forward",
        "residual_rms_m": float(np.sqrt(np.mean(ext.residuals_m ** 2))),
        "residual_max_m": float(ext.residuals_m.max()),
        "hole_pairs": len(ext.residuals_m),
        "board": {"marker_dictionary": board.marker_dictionary, "marker_size_m": board.marker_size_m,
                  "hole_radius_m": board.hole_radius_m},
        "views": per_view,
        "skipped": list(ext.skipped),
    }


def write_extrinsic(path: Path, ext: Extrinsic, board: BoardSpec) -> Path:
    """Write the YAML document of ``ext`` to ``path`` (through a temporary file and a rename)."""
    import os

    import yaml

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(yaml.safe_dump(extrinsic_document(ext, board), sort_keys=False, default_flow_style=None))
    os.replace(tmp, path)
    return path
