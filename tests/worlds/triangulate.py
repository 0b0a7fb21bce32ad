"""Small worlds with known truth for the triangulate and refine tests: a camera along a row of apples.

A camera drives along ENU x (east) at 1.5 m height looking north (optical z = +y) at apples on a canopy
wall ``wall_m`` ahead. Observations are exact projections of the true apples through the true poses,
plus optional Gaussian pixel noise; boxes are the projected 8 cm spheres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from schemas import georef as gs
from schemas import perception as ps
from schemas import sensors as ss
from schemas.types import Intrinsics, matrix_to_quat

FRAME_NS = 33_333_333
APPLE_RADIUS_M = 0.04
# optical axes (x right, y down, z forward) in ENU when looking north: x -> east, y -> -up, z -> north
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
K = Intrinsics(fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, width=1280, height=720)


def camera_table(k: Intrinsics = K) -> pa.Table:
    return ss.CAMERA.table({"camera_frame": ["cam"], "width_px": [k.width], "height_px": [k.height],
                            "fx_px": [k.fx], "fy_px": [k.fy], "cx_px": [k.cx], "cy_px": [k.cy],
                            "distortion_model": ["none"], "distortion": [[]]})


def frame_poses_table(R: np.ndarray, C: np.ndarray, prior: np.ndarray | None = None,
                      frame_id: np.ndarray | None = None) -> pa.Table:
    """FRAME_POSES rows for camera-to-ENU rotations ``R (N, 3, 3)`` and centres ``C (N, 3)``; ``prior``
    rows with NaN have no prior (default: the centres themselves)."""
    n = len(C)
    fid = np.arange(n) if frame_id is None else np.asarray(frame_id)
    prior = C if prior is None else prior
    with np.errstate(invalid="ignore"):
        q = matrix_to_quat(R)
    cols = {"frame_id": fid, "stamp_ns": fid * FRAME_NS, "x_m": C[:, 0], "y_m": C[:, 1], "z_m": C[:, 2],
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]}
    for k, c in enumerate(("prior_x_m", "prior_y_m", "prior_z_m")):
        cols[c] = pa.array(prior[:, k], mask=~np.isfinite(prior).all(1))
    # NaN poses stay NaN values (not nulls), as a corrupt recording would deliver them
    for c in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"):
        cols[c] = pa.array(np.asarray(cols[c], float), type=pa.float64())
    return gs.FRAME_POSES.table(cols)


def project(R: np.ndarray, C: np.ndarray, X: np.ndarray, k: Intrinsics = K) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(F, N, 2)`` and depths ``(F, N)`` of points ``X (N, 3)`` seen by cameras ``(R, C)``."""
    Xc = np.einsum("fji,fnj->fni", R, X[None] - C[:, None])
    z = Xc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([k.fx * Xc[..., 0] / z + k.cx, k.fy * Xc[..., 1] / z + k.cy], -1)
    return uv, z


def tracks_table(track_id: np.ndarray, frame_id: np.ndarray, uv: np.ndarray, depth: np.ndarray | None = None,
                 visible: np.ndarray | None = None, k: Intrinsics = K) -> pa.Table:
    """TRACKS rows: centre ``uv (M, 2)``, box of an 8 cm apple at ``depth`` (20 px when unknown)."""
    m = len(track_id)
    half = np.full(m, 10.0) if depth is None else k.fx * APPLE_RADIUS_M / np.abs(depth)
    return ps.TRACKS.table({
        "track_id": track_id, "frame_id": frame_id, "u_px": uv[:, 0], "v_px": uv[:, 1],
        "x1_px": uv[:, 0] - half, "y1_px": uv[:, 1] - half, "x2_px": uv[:, 0] + half, "y2_px": uv[:, 1] + half,
        "visible": np.ones(m, bool) if visible is None else visible, "source": ["detected"] * m})


@dataclass
class World:
    """True poses ``R (F, 3, 3)``, ``C (F, 3)`` [m, ENU], apples ``X (N, 3)`` and the inputs built from them."""

    R: np.ndarray
    C: np.ndarray
    X: np.ndarray
    tracks: pa.Table
    frame_poses: pa.Table
    camera: pa.Table


def straight_poses(n_frames: int, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    C = np.stack([np.arange(n_frames) * step_m, np.zeros(n_frames), np.full(n_frames, 1.5)], 1)
    return np.repeat(R_NORTH[None], n_frames, 0), C


def wavy_poses(n_frames: int, step_m: float, sway_m: float, sway_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """A vehicle on uneven ground: the path sways sideways and up and down by ``sway_m`` and the camera
    yaws and rolls by ``sway_deg`` over the run, so no rotation of the scene about the path is a gauge."""
    s = np.linspace(0.0, 1.0, n_frames)
    C = np.stack([np.arange(n_frames) * step_m, sway_m * np.sin(2 * np.pi * s),
                  1.5 + sway_m * np.sin(3 * np.pi * s)], 1)
    a = np.radians(sway_deg) * np.sin(2 * np.pi * s + 0.5)
    b = np.radians(sway_deg) * np.cos(3 * np.pi * s)
    yaw = np.stack([np.cos(a), np.sin(a), np.zeros_like(a), -np.sin(a), np.cos(a), np.zeros_like(a),
                    np.zeros_like(a), np.zeros_like(a), np.ones_like(a)], 1).reshape(-1, 3, 3)
    roll = np.stack([np.cos(b), np.zeros_like(b), np.sin(b), np.zeros_like(b), np.ones_like(b), np.zeros_like(b),
                     -np.sin(b), np.zeros_like(b), np.cos(b)], 1).reshape(-1, 3, 3)  # about the optical z
    return np.einsum("nij,jk,nkl->nil", yaw, R_NORTH, roll), C


def row_world(n_frames: int = 40, n_apples: int = 30, step_m: float = 0.05, wall_m: float = 2.0,
              noise_px: float = 0.0, seed: int = 0, sway_m: float = 0.0, sway_deg: float = 0.0) -> World:
    """Apples spread over the part of the wall every frame range sees; each apple is one track observed in
    every frame where it projects inside the image. ``sway_*`` make the path uneven (see wavy_poses)."""
    rng = np.random.default_rng(seed)
    R, C = wavy_poses(n_frames, step_m, sway_m, sway_deg) if sway_m or sway_deg else straight_poses(n_frames, step_m)
    length = (n_frames - 1) * step_m
    X = np.stack([rng.uniform(0.1 * length, 0.9 * length, n_apples), wall_m + rng.uniform(-0.2, 0.2, n_apples),
                  1.5 + rng.uniform(-0.5, 0.5, n_apples)], 1)
    uv, z = project(R, C, X)
    inside = (z > 0) & (uv[..., 0] > 0) & (uv[..., 0] < K.width) & (uv[..., 1] > 0) & (uv[..., 1] < K.height)
    f, a = np.nonzero(inside)
    obs = uv[f, a] + rng.normal(0.0, noise_px, (len(f), 2)) if noise_px else uv[f, a]
    return World(R, C, X, tracks_table(a, f, obs, z[f, a]), frame_poses_table(R, C), camera_table())
