"""Projection of the map into each frame and the Bayesian log-odds update (paper 004 Eq. 5-12), per frame.

For one frame with camera-to-ENU pose ``(R_wc, centre)``: the map points near the camera are moved into the
optical frame (Eq. 5) and projected (Eq. 6); only points with ``0 < Z <= max_depth_m`` inside the image are
kept. The depth check keeps a point only when it is within ``depth_tolerance_m`` of the nearest point on its
z-buffer cell, so points behind a leaf get nothing. Evidence then adds ``log(s / (1 - s))`` of the clamped
confidence ``s`` (Eq. 11) to one class per point:

- a pixel the segmenter calls wood or leaf adds its own confidence to that class;
- a detection box adds its score to *fruit* for the points on fruit pixels of the box (its mask) that lie in
  its 3D box (Eq. 7-10): depth ``Z_center`` the median depth of the box's central region,
  ``W3D = Z w / fx``, ``H3D = Z h / fy``, ``D3D = max(W3D, 0.5 m)``, centred at Eq. 9.

Log-odds are summed as integers of ``logodds_quantum`` so that any grouping of the frames gives the same sums
bit for bit; labels then depend neither on frame order nor on partitioning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.semantic import MapClass
from schemas.types import Intrinsics
from stages.semantic.config import FusionConfig
from stages.semantic.masks import Masks

N_FUSED = 3
"""log-odds columns: wood, leaf, fruit (MapClass 1, 2, 3)"""


@dataclass(frozen=True)
class Steps:
    """Which of the fusion's gates are on (the ablation switches them)."""

    depth_check: bool = True
    box_constraint: bool = True


@dataclass(frozen=True)
class ColumnIndex:
    """Map points sorted into XY columns of ``cell_m`` so a frame reads only the points near its camera.

    ``xyz (M, 3)`` [m, ENU] in the original order; ``order (M,)`` point indices sorted by cell; ``sorted_xyz
    (3, M)`` the coordinates in that order, one contiguous array per axis (a frame's candidates are a few
    contiguous runs of it, read without a random gather); ``start (nx * ny + 1,)`` where each cell's points
    begin in ``order``; ``origin (2,)`` [m].
    """

    xyz: np.ndarray
    order: np.ndarray
    sorted_xyz: np.ndarray
    start: np.ndarray
    origin: np.ndarray
    cell_m: float
    nx: int
    ny: int

    @classmethod
    def build(cls, xyz: np.ndarray, cell_m: float) -> ColumnIndex:
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        origin = xyz[:, :2].min(0) if len(xyz) else np.zeros(2)
        ij = np.floor((xyz[:, :2] - origin) / cell_m).astype(np.int64) if len(xyz) else np.zeros((0, 2), np.int64)
        nx, ny = (int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1) if len(xyz) else (1, 1)
        key = ij[:, 0] * ny + ij[:, 1]
        order = np.argsort(key, kind="stable")
        start = np.searchsorted(key[order], np.arange(nx * ny + 1))
        return cls(xyz, order, np.ascontiguousarray(xyz[order].T), start, origin, float(cell_m), nx, ny)

    def within(self, lo_xy: np.ndarray, hi_xy: np.ndarray) -> np.ndarray:
        """Positions in ``order`` of the points in the columns that meet the XY box ``[lo_xy, hi_xy]`` [m] (a
        superset of the points inside it), increasing."""
        lo = np.floor((np.asarray(lo_xy) - self.origin) / self.cell_m).astype(int)
        hi = np.floor((np.asarray(hi_xy) - self.origin) / self.cell_m).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [self.nx - 1, self.ny - 1])
        if (hi < lo).any():
            return np.zeros(0, np.int64)
        # each map column (fixed x cell) of the window is one contiguous run of the sorted order
        ix = np.arange(lo[0], hi[0] + 1)
        a = self.start[ix * self.ny + lo[1]]
        b = self.start[ix * self.ny + hi[1] + 1]
        lengths = b - a
        if not lengths.sum():
            return np.zeros(0, np.int64)
        offs = np.repeat(a - np.r_[0, np.cumsum(lengths)[:-1]], lengths)
        return np.arange(lengths.sum()) + offs


@dataclass(frozen=True)
class FrameView:
    """The map points visible in one frame: ``idx (n,)`` map indices, ``uv (n, 2)`` [px], ``Xc (n, 3)`` [m,
    optical frame]."""

    idx: np.ndarray
    uv: np.ndarray
    Xc: np.ndarray


def candidates(index: ColumnIndex, K: Intrinsics, R_wc: np.ndarray, centre: np.ndarray,
               max_depth_m: float) -> np.ndarray:
    """Map points in the columns under the camera's view frustum cut at ``max_depth_m``: the XY bounding box
    of the camera centre and the image corners' rays at that depth."""
    corners = np.array([[0, 0], [K.width, 0], [0, K.height], [K.width, K.height]], np.float64)
    rays = np.c_[(corners[:, 0] - K.cx) / K.fx, (corners[:, 1] - K.cy) / K.fy, np.ones(4)] * max_depth_m
    xy = np.vstack([centre[:2], (rays @ R_wc.T)[:, :2] + centre[:2]])
    return index.within(xy.min(0), xy.max(0))


def view(index: ColumnIndex, K: Intrinsics, R_wc: np.ndarray, centre: np.ndarray, cfg: FusionConfig,
         depth_check: bool, pos: np.ndarray | None = None) -> FrameView:
    """Project the map into one frame: Z > 0 (and within max_depth_m), inside the image, and (with the depth
    check) not hidden behind a nearer point of the same z-buffer cell; ``pos`` the candidates when known."""
    pos = candidates(index, K, R_wc, centre, cfg.max_depth_m) if pos is None else pos
    d = [index.sorted_xyz[k, pos] - centre[k] for k in range(3)]
    # Eq. 5 as three axis sums (an (n, 3) @ (3, 3) product is several times slower in NumPy)
    z = d[0] * R_wc[0, 2] + d[1] * R_wc[1, 2] + d[2] * R_wc[2, 2]
    front = np.flatnonzero((z > 0) & (z <= cfg.max_depth_m))
    d = [a[front] for a in d]
    z = z[front]
    x = d[0] * R_wc[0, 0] + d[1] * R_wc[1, 0] + d[2] * R_wc[2, 0]
    y = d[0] * R_wc[0, 1] + d[1] * R_wc[1, 1] + d[2] * R_wc[2, 1]
    u = K.fx * x / z + K.cx
    v = K.fy * y / z + K.cy
    inside = np.flatnonzero((u >= 0) & (u < K.width) & (v >= 0) & (v < K.height))
    keep = front[inside]
    x, y, z, u, v = x[inside], y[inside], z[inside], u[inside], v[inside]
    seen = FrameView(index.order[pos[keep]], np.stack([u, v], 1), np.stack([x, y, z], 1))
    return depth_filter(seen, K, cfg) if depth_check else seen


def depth_filter(v: FrameView, K: Intrinsics, cfg: FusionConfig) -> FrameView:
    """The points of ``v`` within ``depth_tolerance_m`` of the nearest point on their z-buffer cell."""
    if not len(v.idx):
        return v
    c = cfg.zbuffer_cell_px
    cols = (K.width + c - 1) // c
    cell = (v.uv[:, 1] // c).astype(np.int64) * cols + (v.uv[:, 0] // c).astype(np.int64)
    z = v.Xc[:, 2]
    zmin = np.full(cols * ((K.height + c - 1) // c), np.inf)
    np.minimum.at(zmin, cell, z)
    vis = np.flatnonzero(z <= zmin[cell] + cfg.depth_tolerance_m)
    return FrameView(v.idx[vis], v.uv[vis], v.Xc[vis])


def quantised_logodds(confidence: np.ndarray, cfg: FusionConfig) -> np.ndarray:
    """``round(log(s / (1 - s)) / quantum)`` of the clamped confidences ``s`` (Eq. 11), as int64."""
    s = np.clip(np.asarray(confidence, np.float64), cfg.min_confidence, cfg.max_confidence)
    return np.rint(np.log(s / (1.0 - s)) / cfg.logodds_quantum).astype(np.int64)


def box_members(v: FrameView, box: np.ndarray, K: Intrinsics, cfg: FusionConfig, constrain: bool,
                by_u: np.ndarray, u_sorted: np.ndarray) -> np.ndarray:
    """Rows of ``v`` inside the 2D box ``(x1, y1, x2, y2)`` [px] and, with ``constrain``, inside its 3D box
    (Eq. 7-10). ``by_u`` sorts the rows by u and ``u_sorted`` holds the sorted u, so a box reads its strip."""
    x1, y1, x2, y2 = (float(b) for b in box)
    strip = by_u[np.searchsorted(u_sorted, x1, "left"):np.searchsorted(u_sorted, x2, "right")]
    rows = strip[(v.uv[strip, 1] >= y1) & (v.uv[strip, 1] <= y2)]
    if not constrain or not len(rows):
        return rows
    w, h = x2 - x1, y2 - y1
    f = cfg.box_centre_fraction / 2
    cu, cv = (x1 + x2) / 2, (y1 + y2) / 2
    uv = v.uv[rows]
    central = (np.abs(uv[:, 0] - cu) <= f * w) & (np.abs(uv[:, 1] - cv) <= f * h)
    if not central.any():
        return rows[:0]
    zc = float(np.median(v.Xc[rows[central], 2]))
    w3, h3 = zc * w / K.fx, zc * h / K.fy
    d3 = max(w3, cfg.min_box_depth_m)
    xc, yc = zc * (cu - K.cx) / K.fx, zc * (cv - K.cy) / K.fy
    X = v.Xc[rows]
    inside = (np.abs(X[:, 0] - xc) <= w3 / 2) & (np.abs(X[:, 1] - yc) <= h3 / 2) & (np.abs(X[:, 2] - zc) <= d3 / 2)
    return rows[inside]


def frame_evidence(v: FrameView, masks: Masks, boxes: np.ndarray, scores: np.ndarray, K: Intrinsics,
                   cfg: FusionConfig, steps: Steps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The log-odds one frame adds: ``(rows (m,), column (m,) 0 wood / 1 leaf / 2 fruit, increment (m,) int64)``
    over the rows of ``v``."""
    ui = np.clip(v.uv[:, 0].astype(np.int64), 0, K.width - 1)
    vi = np.clip(v.uv[:, 1].astype(np.int64), 0, K.height - 1)
    cls = masks.cls[vi, ui]
    conf = masks.confidence[vi, ui]
    rows = [np.flatnonzero((cls == MapClass.WOOD) | (cls == MapClass.LEAF))]
    cols = [cls[rows[0]].astype(np.int64) - 1]
    inc = [quantised_logodds(conf[rows[0]], cfg)]
    if len(boxes):
        by_u = np.argsort(v.uv[:, 0], kind="stable")
        u_sorted = v.uv[by_u, 0]
        fruit_px = cls == MapClass.FRUIT
        box_inc = quantised_logodds(scores, cfg)
        for j in range(len(boxes)):
            r = box_members(v, boxes[j], K, cfg, steps.box_constraint, by_u, u_sorted)
            if cfg.box_mask == "fruit_pixels":
                r = r[fruit_px[r]]
            rows.append(r)
            cols.append(np.full(len(r), N_FUSED - 1, np.int64))
            inc.append(np.full(len(r), box_inc[j], np.int64))
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(inc)


@dataclass(frozen=True)
class Partial:
    """Summed evidence of some frames: ``idx (k,)`` map points touched, ``logodds (k, 3) int64`` in quanta,
    ``n_obs (k,) int64`` frames that saw each point, ``frames`` fused."""

    idx: np.ndarray
    logodds: np.ndarray
    n_obs: np.ndarray
    frames: int

    @classmethod
    def empty(cls) -> Partial:
        return cls(np.zeros(0, np.int64), np.zeros((0, N_FUSED), np.int64), np.zeros(0, np.int64), 0)


def accumulate(seen: list[np.ndarray], hits: list[tuple[np.ndarray, np.ndarray, np.ndarray]], frames: int) -> Partial:
    """The sums of per-frame evidence: ``seen`` map indices per frame, ``hits`` ``(idx, column, increment)``."""
    all_seen = np.concatenate(seen) if seen else np.zeros(0, np.int64)
    idx, obs_inv = np.unique(all_seen, return_inverse=True)
    n_obs = np.bincount(obs_inv, minlength=len(idx)).astype(np.int64)
    L = np.zeros((len(idx), N_FUSED), np.int64)
    if hits:
        hi = np.concatenate([h[0] for h in hits])
        hc = np.concatenate([h[1] for h in hits])
        hv = np.concatenate([h[2] for h in hits])
        pos = np.searchsorted(idx, hi)
        np.add.at(L, (pos, hc), hv)
    return Partial(idx, L, n_obs, frames)


def reduce(parts: list[Partial], n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``logodds (M, 3) int64`` and ``n_obs (M,) int64`` from partition sums (exact integer adds)."""
    L = np.zeros((n_points, N_FUSED), np.int64)
    n = np.zeros(n_points, np.int64)
    for p in parts:
        L[p.idx] += p.logodds
        n[p.idx] += p.n_obs
    return L, n


def argmax_labels(L: np.ndarray) -> np.ndarray:
    """MapClass of the largest summed log-odds per point (Eq. 12's argmax); -1 where no evidence arrived.

    Ties go to the lower class (wood before leaf before fruit), a fixed rule so the labels are deterministic.
    """
    best = np.argmax(L, axis=1)
    has = (L != 0).any(axis=1)
    return np.where(has, best + 1, -1).astype(np.int8)
