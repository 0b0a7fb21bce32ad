"""A small synthetic orchard shaped like the refine stage's outputs, with known truth.

``make_world`` builds straight rows of trees with apples hanging around the
trunks, a camera driving every corridor looking sideways at the rows, and the
tables the yield stage reads: ``landmarks_refined`` (optionally displaced
within their stated covariance), ``observations`` (boxes of the true sphere,
``w = 2 r fx / z``, optionally noisy), ``poses_refined``, ``camera`` and the
``georef`` dict; plus ``frame_poses`` / ``landmarks_init`` (perturbed copies,
for the report) and ``tracks`` (for the MOT export). The yield, export and
report tests and ``bench/export.py`` use it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas import georef as gs
from schemas import ground_truth as gt
from schemas import landmarks as ls
from schemas import perception as ps
from schemas import sensors as ss
from schemas.reports.georef import GeorefReport
from schemas.types import matrix_to_quat
from stages.common.frames import utm_epsg
from stages.yieldmap.size import silhouette_extent

ORIGIN = (-28.51, -50.88, 960.0)
FX, FY, CX, CY, W, H = 800.0, 780.0, 640.0, 360.0, 1280, 720


@dataclass
class World:
    """Tables for the yield/export/report stages and the truth they were made from."""

    landmarks_refined: pa.Table
    observations: pa.Table
    poses_refined: pa.Table
    frame_poses: pa.Table
    landmarks_init: pa.Table
    tracks: pa.Table
    camera: pa.Table
    georef: GeorefReport
    true_xyz: np.ndarray
    true_radius_m: np.ndarray
    true_row: np.ndarray
    true_tree: np.ndarray
    row_starts: np.ndarray
    row_ends: np.ndarray
    azimuth_deg: float
    info: dict = field(default_factory=dict)


def _camera_table() -> pa.Table:
    return ss.CAMERA.table({"camera_frame": ["cam"], "width_px": [W], "height_px": [H], "fx_px": [FX],
                            "fy_px": [FY], "cx_px": [CX], "cy_px": [CY], "distortion_model": ["none"],
                            "distortion": [[]]})



def georef_report(origin: tuple[float, float, float], crs_epsg: int) -> GeorefReport:
    """A georef report with ``origin`` (lat_deg, lon_deg, h_m) and ``crs_epsg``, the poses taken as ENU."""
    return GeorefReport.model_validate({
        "origin": {"latitude_deg": origin[0], "longitude_deg": origin[1], "altitude_m": origin[2]},
        "crs_epsg": crs_epsg, "fixes": {"total": 0, "used": 0, "rejected": {}}, "align": "none",
        "rotation": "yaw", "priors": {"source": "aligned", "poses": 0, "with_prior": 0}, "frames_with_pose": 0})

def make_world(*, rows: int = 3, trees_per_row: int = 8, apples_per_tree: float = 12.0, row_spacing: float = 3.5,
               tree_spacing: float = 1.0, azimuth_deg: float = 12.0, step_m: float = 0.1, seed: int = 0,
               box_sigma_px: float = 0.0, position_sigma_m: float = 0.0, displace: bool = False,
               radius_mean_m: float = 0.040, radius_sd_m: float = 0.0035, cluster_sd_m: float = 0.15,
               max_depth_m: float = 5.0) -> World:
    """A seeded world (see the module docstring); units are metres and pixels."""
    rng = np.random.default_rng(seed)
    th = math.radians(azimuth_deg)
    d = np.array([math.sin(th), math.cos(th)])        # along the rows
    nrm = np.array([math.cos(th), -math.sin(th)])     # across, to the right of d
    base = np.array([5.0, 3.0])
    length = (trees_per_row - 1) * tree_spacing
    starts = np.array([base + r * row_spacing * nrm for r in range(rows)])
    ends = starts + length * d

    # apples: Poisson per tree, Gaussian around the trunk axis, 0.8-2.8 m high
    xyz, radius, row_of, tree_of = [], [], [], []
    for r in range(rows):
        for t in range(trees_per_row):
            k = rng.poisson(apples_per_tree)
            trunk = starts[r] + t * tree_spacing * d
            along = rng.normal(0.0, cluster_sd_m, k)
            across = rng.uniform(-0.3, 0.3, k)
            p = trunk + along[:, None] * d + across[:, None] * nrm
            z = rng.uniform(0.8, 2.8, k)
            xyz.append(np.column_stack([p, z]))
            radius.append(np.clip(rng.normal(radius_mean_m, radius_sd_m, k), 0.028, 0.052))
            row_of.append(np.full(k, r + 1))
            tree_of.append(np.full(k, (r + 1) * 10000 + t + 1))
    xyz = np.concatenate(xyz)
    radius = np.concatenate(radius)
    row_of = np.concatenate(row_of)
    tree_of = np.concatenate(tree_of)
    n = len(xyz)

    # camera: along every corridor (left of row 0 .. right of the last row), looking at the rows on both sides
    cams_c, cams_f = [], []
    s = np.arange(-2.0, length + 2.0 + 1e-9, step_m)
    for c in range(rows + 1):
        offset = (c - 0.5) * row_spacing
        line = base + offset * nrm
        for look in (+1.0, -1.0):  # towards higher / lower row numbers
            if (c == 0 and look < 0) or (c == rows and look > 0):
                continue
            direction = s if look > 0 else s[::-1]
            pts = line + direction[:, None] * d
            cams_c.append(np.column_stack([pts, np.full(len(pts), 1.8)]))
            cams_f.append(np.tile(np.append(look * nrm, 0.0), (len(pts), 1)))
    C = np.concatenate(cams_c)
    zf = np.concatenate(cams_f)
    down = np.array([0.0, 0.0, -1.0])
    xr = np.cross(down, zf)
    R = np.stack([xr, np.broadcast_to(down, xr.shape), zf], axis=2)  # columns x, y, z of the camera in ENU
    m = len(C)
    fid = np.arange(m, dtype=np.int64)
    stamp = 1_741_975_200_000_000_000 + fid * 33_333_333

    # observations: every apple in front of the camera within max depth and inside the image
    # (frames in chunks, apples pre-selected by the chunk's bounding box, so paper-scale worlds fit in memory)
    fi_l, ai_l, z_l, x_l, y_l, u_l, v_l = [], [], [], [], [], [], []
    for c0 in range(0, m, 256):
        cc, rr = C[c0:c0 + 256], R[c0:c0 + 256]
        lo, hi = cc.min(axis=0) - max_depth_m, cc.max(axis=0) + max_depth_m
        cand = np.flatnonzero(((xyz >= lo) & (xyz <= hi)).all(axis=1))
        pc = np.einsum("mji,mnj->mni", rr, xyz[None, cand, :] - cc[:, None, :])  # R^T (X - C)
        zc = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = FX * pc[..., 0] / zc + CX
            v = FY * pc[..., 1] / zc + CY
        vis = (zc > 0.5) & (zc <= max_depth_m) & (u > 0) & (u < W) & (v > 0) & (v < H)
        f, a = np.nonzero(vis)
        fi_l.append(f + c0)
        ai_l.append(cand[a])
        z_l.append(zc[f, a])
        x_l.append(pc[..., 0][f, a])
        y_l.append(pc[..., 1][f, a])
        u_l.append(u[f, a])
        v_l.append(v[f, a])
    fi, ai = np.concatenate(fi_l), np.concatenate(ai_l)
    z_obs, u_all, v_all = np.concatenate(z_l), np.concatenate(u_l), np.concatenate(v_l)
    x_obs, y_obs = np.concatenate(x_l), np.concatenate(y_l)
    # the box of a sphere's silhouette (exact perspective: wider than 2 r f / z away from the optical axis)
    w_px = silhouette_extent(radius[ai], x_obs, z_obs, FX) + box_sigma_px * rng.standard_normal(len(fi))
    h_px = silhouette_extent(radius[ai], y_obs, z_obs, FY) + box_sigma_px * rng.standard_normal(len(fi))
    # a box the image border cuts is not the fruit's box: like a real detector's, those views are not kept
    inside = ((u_all - w_px / 2 >= 3) & (u_all + w_px / 2 <= W - 3) & (v_all - h_px / 2 >= 3)
              & (v_all + h_px / 2 <= H - 3))
    fi, ai, w_px, h_px, u_all, v_all = fi[inside], ai[inside], w_px[inside], h_px[inside], u_all[inside], v_all[inside]
    seen = np.bincount(ai, minlength=n)
    keep_apple = seen >= 5
    ok = keep_apple[ai]
    fi, ai, w_px, h_px = fi[ok], ai[ok], w_px[ok], h_px[ok]
    uu, vv = u_all[ok], v_all[ok]
    ids = np.flatnonzero(keep_apple)
    track_of_apple = np.full(n, -1, np.int64)
    track_of_apple[ids] = 1000 + ids
    observations = ls.OBSERVATIONS.table({
        "track_id": track_of_apple[ai], "frame_id": fi.astype(np.int64), "u_px": uu, "v_px": vv,
        "w_px": np.maximum(w_px, 1.0), "h_px": np.maximum(h_px, 1.0), "inlier": np.ones(len(fi), bool)})

    cov = np.zeros((len(ids), 9))
    lxyz = xyz[ids].copy()
    if position_sigma_m > 0:
        cov[:, [0, 4, 8]] = position_sigma_m ** 2
        if displace:
            lxyz += position_sigma_m * rng.standard_normal(lxyz.shape)
    nobs = np.bincount(ai, minlength=n)[ids]
    landmarks = ls.LANDMARKS_REFINED.table({
        "track_id": 1000 + ids, "x_m": lxyz[:, 0], "y_m": lxyz[:, 1], "z_m": lxyz[:, 2], "cov_m2": cov,
        "n_obs": nobs.astype(np.int32), "reproj_before_px": np.full(len(ids), 20.0, np.float32),
        "reproj_after_px": np.full(len(ids), 2.0, np.float32)})
    q = matrix_to_quat(R)
    poses = ls.POSES_REFINED.table({
        "frame_id": fid, "stamp_ns": stamp, "x_m": C[:, 0], "y_m": C[:, 1], "z_m": C[:, 2],
        "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3], "dt_m": np.zeros(m), "dr_deg": np.zeros(m)})
    drift = np.column_stack([0.2 * np.sin(fid / 40.0), 0.15 * np.cos(fid / 55.0), np.zeros(m)])
    fused = C + drift
    null = pa.nulls(m, pa.float64())
    frame_poses = gs.FRAME_POSES.table({
        "frame_id": fid, "stamp_ns": stamp, "x_m": fused[:, 0], "y_m": fused[:, 1], "z_m": fused[:, 2],
        "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3], "prior_x_m": null, "prior_y_m": null,
        "prior_z_m": null})
    init_xyz = lxyz + 0.1 * rng.standard_normal(lxyz.shape)
    landmarks_init = ls.LANDMARKS_INIT.table({
        "track_id": 1000 + ids, "x_m": init_xyz[:, 0], "y_m": init_xyz[:, 1], "z_m": init_xyz[:, 2],
        "n_obs": nobs.astype(np.int32), "n_inliers": nobs.astype(np.int32),
        "max_parallax_deg": np.full(len(ids), 30.0, np.float32), "median_reproj_px": np.full(len(ids), 3.0, np.float32),
        "range_m": np.full(len(ids), 1.8, np.float32), "status": ["accepted"] * len(ids),
        "reject_reason": pa.nulls(len(ids), pa.string()), "merged_into": pa.nulls(len(ids), pa.int64())})
    tracks = ps.TRACKS.table({
        "track_id": track_of_apple[ai], "frame_id": fi.astype(np.int64), "u_px": uu, "v_px": vv,
        "x1_px": uu - w_px / 2, "y1_px": vv - h_px / 2, "x2_px": uu + w_px / 2, "y2_px": vv + h_px / 2,
        "visible": np.ones(len(fi), bool), "source": ["detected"] * len(fi),
        "score": np.full(len(fi), 0.9, np.float32)})
    georef = georef_report(ORIGIN, utm_epsg(ORIGIN[0], ORIGIN[1]))
    return World(landmarks, observations, poses, frame_poses, landmarks_init, tracks, _camera_table(), georef,
                 xyz[ids], radius[ids], row_of[ids], tree_of[ids], starts, ends, azimuth_deg,
                 {"all_xyz": xyz, "all_radius": radius, "all_row": row_of, "seen": seen})


def write_truth(world: World, folder: Path, density_kg_m3: float, visible_frames: np.ndarray | None = None) -> Path:
    """A truth folder (``schemas.ground_truth`` layout: scene.json, apples, rows) for ``world``; returns it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    xyz, r, row = world.info["all_xyz"], world.info["all_radius"], world.info["all_row"]
    n = len(xyz)
    seen = world.info["seen"] if visible_frames is None else visible_frames
    mass = density_kg_m3 * 4.0 / 3.0 * math.pi * r ** 3
    (folder / "scene.json").write_text(json.dumps({"origin": {"latitude_deg": ORIGIN[0], "longitude_deg": ORIGIN[1],
                                                              "altitude_m": ORIGIN[2]}}))
    apples = gt.APPLES.table({
        "apple_id": np.arange(n), "row_id": row.astype(np.int32), "tree_id": np.zeros(n, np.int64),
        "cluster_id": np.arange(n), "x_m": xyz[:, 0], "y_m": xyz[:, 1], "z_m": xyz[:, 2], "radius_mm": 1000.0 * r,
        "mass_kg": mass, "density_kg_m3": np.full(n, density_kg_m3), "depth_in_canopy_m": np.zeros(n),
        "n_frames_visible": seen.astype(np.int32), "n_frames_any_pixel": seen.astype(np.int32),
        "max_visibility": np.ones(n, np.float32), "visible_ever": seen > 0})
    import pyarrow.parquet as pq

    pq.write_table(apples, folder / "apples.parquet")
    k = len(world.row_starts)
    s, e = world.row_starts, world.row_ends
    rows = gt.ROWS.table({
        "row_id": np.arange(1, k + 1, dtype=np.int32), "cultivar": ["Fuji"] * k, "fruit_row": np.ones(k, bool),
        "start_x_m": s[:, 0], "start_y_m": s[:, 1], "start_z_m": np.zeros(k),
        "end_x_m": e[:, 0], "end_y_m": e[:, 1], "end_z_m": np.zeros(k),
        "azimuth_deg": np.full(k, world.azimuth_deg), "thickness_m": np.full(k, 0.6),
        "canopy_bottom_m": np.full(k, 0.5), "canopy_top_m": np.full(k, 3.0), "leaf_density_factor": np.ones(k),
        "n_trees": np.zeros(k, np.int32), "n_apples": np.bincount(row, minlength=k + 1)[1:].astype(np.int32),
        "mass_kg": np.bincount(row, weights=mass, minlength=k + 1)[1:]})
    pq.write_table(rows, folder / "rows.parquet")
    return folder
