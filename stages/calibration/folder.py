"""A calibration folder on disk: the camera's intrinsics, the board, and the views (an image and a scan each).

Layout (``sim.calibration_board`` writes one)::

    FOLDER/intrinsics.yaml   fx, fy, cx, cy [px], width_px, height_px, optional distortion (OpenCV order)
    FOLDER/board.yaml        the board (fields of BoardSpec); optional: the default board otherwise
    FOLDER/<view>.png|.jpg   the camera image of one board pose
    FOLDER/<view>.ply|.pcd|.npy   the LiDAR scan of the same pose, in the LiDAR frame [m] (npy: (N, >=3))

Views pair an image and a scan by file stem, in name order. Anything else in the folder (e.g. ``truth/``) is
ignored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from schemas.errors import ConfigError, InputDataError, InputNotFoundError
from stages.calibration.markers import Intrinsics

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
SCAN_SUFFIXES = (".ply", ".pcd", ".npy")


@dataclass(frozen=True)
class View:
    """One board pose: its image file and scan file."""

    name: str
    image: Path
    scan: Path


def read_intrinsics(path: Path) -> Intrinsics:
    """The pinhole intrinsics in ``path`` (YAML: fx, fy, cx, cy [px], optional distortion)."""
    if not path.is_file():
        raise InputNotFoundError(f"{path}: no camera intrinsics (YAML with fx, fy, cx, cy in px)")
    try:
        d = yaml.safe_load(path.read_text()) or {}
        K = np.array([[float(d["fx"]), 0.0, float(d["cx"])], [0.0, float(d["fy"]), float(d["cy"])], [0, 0, 1.0]])
        dist = np.asarray(d.get("distortion") or [0.0, 0.0, 0.0, 0.0, 0.0], float)
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: unreadable intrinsics ({type(exc).__name__}: {exc}); expected fx, fy, cx, cy "
                          f"[px]") from None
    return Intrinsics(K=K, dist=dist)


def list_views(folder: Path) -> list[View]:
    """The views of ``folder``: every image with a scan of the same stem, by name."""
    if not folder.is_dir():
        raise InputNotFoundError(f"{folder}: no calibration folder")
    images = {p.stem: p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    scans = {p.stem: p for p in folder.iterdir() if p.suffix.lower() in SCAN_SUFFIXES}
    views = [View(s, images[s], scans[s]) for s in sorted(images.keys() & scans.keys())]
    if not views:
        raise InputNotFoundError(f"{folder}: no views (an image {'/'.join(IMAGE_SUFFIXES)} and a scan "
                                 f"{'/'.join(SCAN_SUFFIXES)} with the same name)")
    return views


def read_image(path: Path) -> np.ndarray:
    """The image in ``path`` as uint8 (grey or BGR)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputDataError(f"{path}: not a readable image")
    return img


def read_scan(path: Path) -> np.ndarray:
    """The scan's points ``(N, 3)`` float64 in the LiDAR frame [m]; non-finite points dropped."""
    if path.suffix.lower() == ".npy":
        try:
            a = np.load(path)
        except (OSError, ValueError) as exc:
            raise InputDataError(f"{path}: not a readable .npy scan ({exc})") from None
        if a.ndim != 2 or a.shape[1] < 3:
            raise InputDataError(f"{path}: a .npy scan is (N, >=3) x, y, z [m], got shape {a.shape}")
        xyz = np.asarray(a[:, :3], float)
    else:
        import open3d as o3d

        xyz = np.asarray(o3d.io.read_point_cloud(str(path)).points, float)
        if len(xyz) == 0:
            raise InputDataError(f"{path}: no points read from the scan")
    return xyz[np.all(np.isfinite(xyz), axis=1)]
