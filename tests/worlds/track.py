"""A small rendered orchard row with known truth, for the tracker tests.

The camera drives along ENU x (east) at a fixed height, looking north (optical z =
+y) at a textured canopy plane; apples are shaded spheres a little in front of the
canopy, leaves are ellipses nearer to the camera that occlude them. Every frame
records, per apple, the true box and the fraction of its disc left visible, so
tests can score identities against truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from schemas import georef as gs
from schemas import perception as ps
from schemas import sensors as ss
from schemas.table import TableRef
from schemas.types import Intrinsics, matrix_to_quat
from stages.common.poses import Poses

T0_NS = 1_741_000_000_000_000_000
FRAME_NS = 33_333_333

# optical axes (x right, y down, z forward) in ENU when looking north: x -> east, y -> -up, z -> north
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def yaw(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class World:
    """A rendered sequence: intrinsics, true poses, apples (ENU centres, radii) and per-frame truth."""

    K: Intrinsics
    poses: list[Poses]
    apples: np.ndarray
    radii: np.ndarray
    images: list[np.ndarray] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)
    """per frame: (m, 4) true box of every apple (NaN when behind the camera)"""
    visibility: list[np.ndarray] = field(default_factory=list)
    """per frame: (m,) fraction of each apple's disc visible in the image (0 when hidden or outside)"""

    @property
    def n_frames(self) -> int:
        return len(self.poses)


def make_world(n_frames: int = 40, width: int = 640, height: int = 480, fx: float = 520.0,
               step_m: float = 0.04, n_apples: int = 30, n_leaves: int = 12, yaw_amp_deg: float = 0.0,
               canopy_m: float = 1.6, seed: int = 0, apples: np.ndarray | None = None,
               leaves: np.ndarray | None = None, leaf_size_m: float | None = None) -> World:
    """Render a row: ``step_m`` camera advance per frame [m], apples 0.05-0.35 m in front of the canopy.

    ``apples`` / ``leaves`` ``(n, 3)`` ENU centres replace the random ones; ``leaf_size_m`` fixes
    every leaf's semi-axes (random 3-6 cm otherwise).
    """
    rng = np.random.default_rng(seed)
    K = Intrinsics(fx, fx, (width - 1) / 2, (height - 1) / 2, width, height)
    cam_h = 1.5
    poses = [Poses.from_arrays([yaw(np.radians(yaw_amp_deg) * np.sin(2 * np.pi * t / 25.0)) @ R_NORTH],
                               [np.array([t * step_m, 0.0, cam_h])]) for t in range(n_frames)]
    half_w = (width / 2) / fx * canopy_m
    x_lo, x_hi = -half_w, (n_frames - 1) * step_m + half_w
    if apples is None:
        apples = np.stack([rng.uniform(x_lo, x_hi, n_apples), canopy_m - rng.uniform(0.05, 0.35, n_apples),
                           cam_h + rng.uniform(-0.6, 0.6, n_apples)], axis=1)
    n_apples = len(apples)
    radii = rng.uniform(0.035, 0.045, n_apples)
    tones = rng.uniform(0.75, 1.0, n_apples)
    if leaves is None:
        leaves = np.stack([rng.uniform(x_lo, x_hi, n_leaves), rng.uniform(0.9, 1.2, n_leaves),
                           cam_h + rng.uniform(-0.6, 0.6, n_leaves)], axis=1)
    n_leaves = len(leaves)
    leaf_axes = rng.uniform(0.03, 0.06, (n_leaves, 2)) if leaf_size_m is None else np.full((n_leaves, 2), leaf_size_m)
    leaf_angle = rng.uniform(0, 180, n_leaves)

    # canopy texture: 5 mm per texel over the plane y = canopy_m, x in [x_lo - 1, x_hi + 1], z in [0, 3]
    res = 0.005
    tex_x0, tex_z1 = x_lo - 1.0, 3.0
    tw, th = int((x_hi - x_lo + 2.0) / res), int(3.0 / res)
    noise = rng.normal(0, 1, (th, tw)).astype(np.float32)
    coarse = cv2.GaussianBlur(noise, (0, 0), 6)
    fine = cv2.GaussianBlur(noise, (0, 0), 1.2)
    lum = 0.5 + 2.5 * coarse + 0.35 * fine
    tex = np.clip(np.stack([40 * lum, 110 * lum + 20, 50 * lum], axis=2), 0, 255).astype(np.uint8)

    world = World(K, poses, apples, radii)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    rays_c = np.stack([(u - K.cx) / fx, (v - K.cy) / fx, np.ones_like(u)], axis=2)
    yy, xx = np.mgrid[-64:65, -64:65].astype(np.float64)
    for pose in poses:
        d = rays_c @ pose.R_wc[0].T
        s = (canopy_m - pose.centre[0][1]) / d[..., 1]
        px, pz = pose.centre[0][0] + s * d[..., 0], pose.centre[0][2] + s * d[..., 2]
        mapx = ((px - tex_x0) / res).astype(np.float32)
        mapy = ((tex_z1 - pz) / res).astype(np.float32)
        img = cv2.remap(tex, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT).astype(np.float64)
        ids = np.full((height, width), -1, np.int32)
        uv, z = pose.project(K, apples, 0)
        r_px = fx * radii / np.where(z > 0, z, np.nan)
        order = np.argsort(-np.nan_to_num(z, nan=-1.0))
        for i in order:
            if not (z[i] > 0) or not np.isfinite(uv[i]).all():
                continue
            cu, cv_ = uv[i]
            R = r_px[i]
            if cu + R < 0 or cu - R > width - 1 or cv_ + R < 0 or cv_ - R > height - 1:
                continue
            iu, iv = int(round(cu)), int(round(cv_))
            m = int(np.ceil(R)) + 1
            u0, u1, v0, v1 = max(0, iu - m), min(width, iu + m + 1), max(0, iv - m), min(height, iv + m + 1)
            du = np.arange(u0, u1)[None, :] - cu
            dv = np.arange(v0, v1)[:, None] - cv_
            rr = np.sqrt(du ** 2 + dv ** 2) / R
            inside = rr <= 1.0
            shade = np.sqrt(np.clip(1 - rr ** 2, 0, 1))
            spec = np.exp(-(((du + 0.35 * R) ** 2 + (dv + 0.35 * R) ** 2) / (0.08 * R * R)))
            col = np.stack([25 + 20 * shade, 25 + 30 * shade, (90 + 150 * shade) * tones[i]], axis=2)
            col += 120 * spec[..., None]
            patch = img[v0:v1, u0:u1]
            patch[inside] = np.clip(col[inside], 0, 255)
            ids[v0:v1, u0:u1][inside] = i
        luv, lz = pose.project(K, leaves, 0)
        for j in np.argsort(-lz):
            if not (lz[j] > 0) or not np.isfinite(luv[j]).all():
                continue
            axes = (max(1, int(fx * leaf_axes[j, 0] / lz[j])), max(1, int(fx * leaf_axes[j, 1] / lz[j])))
            centre = (int(round(luv[j, 0])), int(round(luv[j, 1])))
            cv2.ellipse(img, centre, axes, leaf_angle[j], 0, 360, (30, 150, 60), -1)
            cv2.ellipse(ids, centre, axes, leaf_angle[j], 0, 360, -1, -1)
        boxes = np.concatenate([uv - r_px[:, None], uv + r_px[:, None]], axis=1)
        area = np.pi * r_px ** 2
        counts = np.bincount(ids[ids >= 0], minlength=len(apples))
        vis = np.where(np.isfinite(area) & (area > 0), counts / np.where(area > 0, area, 1), 0.0)
        world.images.append(np.clip(img, 0, 255).astype(np.uint8))
        world.boxes.append(boxes)
        world.visibility.append(np.clip(vis, 0, 1))
    return world


def detections_table(world: World, min_visible: float = 0.5, miss: float = 0.0, jitter_px: float = 0.0,
                     false_per_frame: float = 0.0, seed: int = 1, skip_frames: tuple[int, ...] = ()) -> pa.Table:
    """DETECTIONS of the apples at least ``min_visible`` visible, with misses, jitter and false boxes."""
    rng = np.random.default_rng(seed)
    cols: dict[str, list] = {k: [] for k in ("frame_id", "det_id", "x1_px", "y1_px", "x2_px", "y2_px", "score",
                                             "class_id")}
    for t in range(world.n_frames):
        if t in skip_frames:
            continue
        keep = np.flatnonzero((world.visibility[t] >= min_visible) & (rng.uniform(size=len(world.apples)) >= miss))
        b = world.boxes[t][keep] + rng.normal(0, jitter_px, (len(keep), 4)) if jitter_px else world.boxes[t][keep]
        sc = rng.uniform(0.6, 0.95, len(keep))
        n_fp = rng.poisson(false_per_frame) if false_per_frame else 0
        if n_fp:
            c = rng.uniform([0, 0], [world.K.width, world.K.height], (n_fp, 2))
            h = rng.uniform(8, 20, (n_fp, 1))
            b = np.vstack([b, np.hstack([c - h, c + h])])
            sc = np.concatenate([sc, rng.uniform(0.55, 0.7, n_fp)])
        for j in range(len(b)):
            cols["frame_id"].append(t)
            cols["det_id"].append(j)
            for k, name in enumerate(("x1_px", "y1_px", "x2_px", "y2_px")):
                cols[name].append(float(b[j, k]))
            cols["score"].append(float(sc[j]))
            cols["class_id"].append(0)
    return ps.DETECTIONS.table(cols)


def frame_poses_table(world: World, skip: tuple[int, ...] = ()) -> pa.Table:
    """FRAME_POSES of every frame (except ``skip``) from the true poses."""
    fid = [t for t in range(world.n_frames) if t not in skip]
    R = np.stack([world.poses[t].R_wc[0] for t in fid]) if fid else np.zeros((0, 3, 3))
    c = np.stack([world.poses[t].centre[0] for t in fid]) if fid else np.zeros((0, 3))
    q = matrix_to_quat(R) if fid else np.zeros((0, 4))
    cols = {"frame_id": fid, "stamp_ns": [T0_NS + t * FRAME_NS for t in fid],
            "x_m": c[:, 0], "y_m": c[:, 1], "z_m": c[:, 2],
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]}
    for k in ("prior_x_m", "prior_y_m", "prior_z_m"):
        cols[k] = pa.nulls(len(fid), pa.float64())
    return gs.FRAME_POSES.table(cols)


def camera_table(world: World) -> pa.Table:
    K = world.K
    return ss.CAMERA.table({"camera_frame": ["cam"], "width_px": [K.width], "height_px": [K.height],
                            "fx_px": [K.fx], "fy_px": [K.fy], "cx_px": [K.cx], "cy_px": [K.cy],
                            "distortion_model": ["none"], "distortion": [[]]})


def frames_ref(world: World, path, corrupt: tuple[int, ...] = (), per_group: int = 16) -> TableRef:
    """Write the frames as JPEG rows of a FRAMES Parquet file (``corrupt`` frames get garbage bytes)."""
    images = []
    for t, img in enumerate(world.images):
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 92])
        assert ok
        images.append(b"\x00not a jpeg" if t in corrupt else buf.tobytes())
    n = len(images)
    table = ss.FRAMES.table({"frame_id": np.arange(n), "stamp_ns": T0_NS + np.arange(n) * FRAME_NS,
                             "encoding": ["jpeg"] * n, "width_px": [world.K.width] * n,
                             "height_px": [world.K.height] * n, "image": images, "path": [None] * n})
    pq.write_table(table, str(path), row_group_size=per_group)
    return TableRef(str(path), ss.FRAMES)


def identity_report(tracks: pa.Table, world: World, min_visible: float = 0.5, iou_min: float = 0.5) -> dict:
    """Per apple, which track ids cover it: ``{apple: {"frames": n visible, "ids": {id: frames}}}``.

    A track row covers an apple in a frame when it is visible and its box has IoU >= ``iou_min``
    with the apple's true box; only apples at least ``min_visible`` visible count.
    """
    from stages.common.boxes import iou_matrix

    out: dict[int, dict] = {}
    fid = tracks.column("frame_id").to_numpy()
    tid = tracks.column("track_id").to_numpy()
    vis = tracks.column("visible").to_numpy(zero_copy_only=False)
    box = np.stack([tracks.column(c).to_numpy() for c in ("x1_px", "y1_px", "x2_px", "y2_px")], 1) \
        if tracks.num_rows else np.zeros((0, 4))
    for t in range(world.n_frames):
        apples = np.flatnonzero(world.visibility[t] >= min_visible)
        for a in apples:
            out.setdefault(int(a), {"frames": 0, "ids": {}})["frames"] += 1
        rows = np.flatnonzero((fid == t) & vis)
        if not len(rows) or not len(apples):
            continue
        iou = iou_matrix(world.boxes[t][apples], box[rows])
        for ai, a in enumerate(apples):
            j = int(np.argmax(iou[ai]))
            if iou[ai, j] >= iou_min:
                ids = out[int(a)]["ids"]
                ids[int(tid[rows[j]])] = ids.get(int(tid[rows[j]]), 0) + 1
    return out
