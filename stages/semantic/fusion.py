"""Projection of the map into each frame and the Bayesian log-odds update (paper 004 Eq. 5-12), per frame.

For one frame with camera-to-ENU pose ``(R_wc, centre)``: the map points near the camera are moved into the
optical frame (Eq. 5) and projected (Eq. 6); only points with ``0 < Z <= max_depth_m`` inside the image are
kept. The depth check keeps a point only when it is within ``depth_tolerance_m`` of the nearest point on its
z-buffer cell, so points behind a leaf get nothing. Evidence then adds ``log(s / (1 - s))`` of the clamped
confidence ``s`` (Eq. 11) to one class per point:

- a pixel the segmenter calls wood or leaf adds its own confidence to that class, unless the point carries a
  detection's fruit evidence in the same frame (``box_excludes_pixels``: one mask per point, as the paper's
  box-prompted instance masks);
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

    ``xyz (M, 3)`` [m, ENU] in the original order; ``order (M,)`` point indices sorted by cell; ``local (3, M)
    float32`` the coordinates in that order relative to ``origin3``, one contiguous row per axis (a frame's
    candidates are a few contiguous runs of it, copied without a random gather; float32 keeps 10 um at 100 m
    and halves the memory traffic); ``start (nx * ny + 1,)`` where each cell's points begin in ``order``;
    ``origin3 (3,)`` [m] the map's lower corner (its XY is the grid's origin).
    """

    xyz: np.ndarray
    order: np.ndarray
    local: np.ndarray
    start: np.ndarray
    origin3: np.ndarray
    cell_m: float
    nx: int
    ny: int

    @classmethod
    def build(cls, xyz: np.ndarray, cell_m: float) -> ColumnIndex:
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        origin3 = xyz.min(0) if len(xyz) else np.zeros(3)
        ij = np.floor((xyz[:, :2] - origin3[:2]) / cell_m).astype(np.int64) if len(xyz) else np.zeros((0, 2), int)
        nx, ny = (int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1) if len(xyz) else (1, 1)
        key = ij[:, 0] * ny + ij[:, 1]
        order = np.argsort(key, kind="stable")
        start = np.searchsorted(key[order], np.arange(nx * ny + 1))
        local = np.ascontiguousarray((xyz[order] - origin3).T, dtype=np.float32)
        return cls(xyz, order, local, start, origin3, float(cell_m), nx, ny)

    def runs(self, footprint_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(first, stop)`` positions in ``order`` of the runs of points in the columns that meet the convex
        hull of ``footprint_xy (P, 2)`` [m]: one run per x column of cells, its y cells cut to the hull's span
        over that column (a superset of the points above the hull)."""
        p = (np.asarray(footprint_xy, np.float64) - self.origin3[:2]) / self.cell_m
        x_lo, x_hi = max(int(np.floor(p[:, 0].min())), 0), min(int(np.floor(p[:, 0].max())), self.nx - 1)
        if x_hi < x_lo:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        y_lo, y_hi = _hull_span_per_strip(p, np.arange(x_lo, x_hi + 2, dtype=np.float64))
        ix = np.arange(x_lo, x_hi + 1)
        lo = np.maximum(np.floor(y_lo), 0).astype(np.int64)
        hi = np.minimum(np.floor(y_hi), self.ny - 1).astype(np.int64)
        ok = np.isfinite(y_lo) & (hi >= lo)
        ix, lo, hi = ix[ok], lo[ok], hi[ok]
        first, stop = self.start[ix * self.ny + lo], self.start[ix * self.ny + hi + 1]
        keep = stop > first
        return first[keep], stop[keep]


def _hull_span_per_strip(p: np.ndarray, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least and largest y of the convex hull of ``p (P, 2)`` within each strip ``bounds[s] <= x <= bounds[s+1]``.

    The extremes of a convex polygon cut by a strip lie on its vertices inside the strip or where its edges
    cross the strip's two lines; every segment between two points of ``p`` lies in the hull, so crossing all of
    them (not only the hull's edges) gives the same extremes."""
    i, j = np.triu_indices(len(p), 1)
    x0, y0, x1, y1 = p[i, 0], p[i, 1], p[j, 0], p[j, 1]
    dx = np.where(x1 != x0, x1 - x0, 1.0)
    t = (bounds[:, None] - x0) / dx
    cross = (x1 != x0) & (t >= 0) & (t <= 1)
    y = np.where(cross, y0 + t * (y1 - y0), np.nan)
    line_lo = np.where(cross.any(1), np.nanmin(np.where(cross, y, np.inf), 1), np.inf)
    line_hi = np.where(cross.any(1), np.nanmax(np.where(cross, y, -np.inf), 1), -np.inf)
    lo = np.minimum(line_lo[:-1], line_lo[1:])
    hi = np.maximum(line_hi[:-1], line_hi[1:])
    strip = np.floor(p[:, 0] - bounds[0]).astype(np.int64)
    inside = (strip >= 0) & (strip < len(lo))
    np.minimum.at(lo, strip[inside], p[inside, 1])
    np.maximum.at(hi, strip[inside], p[inside, 1])
    return np.where(np.isfinite(lo), lo, np.nan), hi


@dataclass(frozen=True)
class FrameView:
    """The map points visible in one frame: ``idx (n,)`` map indices, ``uv (n, 2)`` [px], ``Xc (n, 3)`` [m,
    optical frame], both float32."""

    idx: np.ndarray
    uv: np.ndarray
    Xc: np.ndarray


def footprint(K: Intrinsics, R_wc: np.ndarray, centre: np.ndarray, max_depth_m: float) -> np.ndarray:
    """XY [m, ENU] of the view frustum's corners cut at ``max_depth_m``: the camera centre and the image
    corners' rays at that depth (the frustum's XY shadow is their convex hull)."""
    corners = np.array([[0, 0], [K.width, 0], [0, K.height], [K.width, K.height]], np.float64)
    rays = np.c_[(corners[:, 0] - K.cx) / K.fx, (corners[:, 1] - K.cy) / K.fy, np.ones(4)] * max_depth_m
    return np.vstack([centre[:2], (rays @ R_wc.T)[:, :2] + centre[:2]])


def candidates(index: ColumnIndex, K: Intrinsics, R_wc: np.ndarray, centre: np.ndarray,
               max_depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Runs ``(first, stop)`` of the map points in the columns under the camera's view frustum cut at
    ``max_depth_m`` (per-frame culling with the column index)."""
    return index.runs(footprint(K, R_wc, centre, max_depth_m))


def n_candidates(runs: tuple[np.ndarray, np.ndarray]) -> int:
    """Points in the runs of :func:`candidates`."""
    return int((runs[1] - runs[0]).sum())


def view(index: ColumnIndex, K: Intrinsics, R_wc: np.ndarray, centre: np.ndarray, cfg: FusionConfig,
         depth_check: bool, runs: tuple[np.ndarray, np.ndarray] | None = None) -> FrameView:
    """Project the map into one frame: Z > 0 (and within max_depth_m), inside the image, and (with the depth
    check) not hidden behind a nearer point of the same z-buffer cell; ``runs`` the candidates when known.

    Eq. 5-6 in homogeneous form on float32 rows: ``(u z, v z, z) = K R^T (p - c)``, one multiply-add row per
    output, read in place from each run of the index (no copy of the candidates), and the image test
    ``0 <= u z < W z`` needs no division; only the points that pass are divided by z and gathered."""
    first, stop = candidates(index, K, R_wc, centre, cfg.max_depth_m) if runs is None else runs
    KR = np.array([[K.fx, 0, K.cx], [0, K.fy, K.cy], [0, 0, 1.0]]) @ np.asarray(R_wc, np.float64).T
    t = -KR @ (np.asarray(centre, np.float64) - index.origin3)
    rows = [(KR[r].astype(np.float32), np.float32(t[r])) for r in range(3)]
    limits = np.float32(cfg.max_depth_m), np.float32(K.width), np.float32(K.height)
    parts = [_project_run(index.local[:, a:b], rows, limits) for a, b in zip(first.tolist(), stop.tolist())]
    idx = np.concatenate([index.order[a:][p[0]] for a, p in zip(first.tolist(), parts)]) if parts else \
        np.zeros(0, np.int64)
    uz, vz, z = (np.concatenate([p[k] for p in parts]) if parts else np.zeros(0, np.float32) for k in (1, 2, 3))
    u = np.minimum(uz / z, np.nextafter(limits[1], np.float32(0)))
    v = np.minimum(vz / z, np.nextafter(limits[2], np.float32(0)))
    if depth_check:
        vis = visible(u, v, z, K, cfg)
        idx, u, v, z = idx[vis], u[vis], v[vis], z[vis]
    x = (u - np.float32(K.cx)) * z / np.float32(K.fx)
    y = (v - np.float32(K.cy)) * z / np.float32(K.fy)
    return FrameView(idx, np.stack([u, v], 1), np.stack([x, y, z], 1))


def _project_run(P: np.ndarray, rows, limits) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(kept, u z, v z, z)`` of the points of one run ``P (3, n) float32`` in front and inside the image."""
    uz, vz, z = (_affine_row(P, r, t) for r, t in rows)
    max_depth, width, height = limits
    ok = z > 0
    ok &= z <= max_depth
    ok &= uz >= 0
    ok &= vz >= 0
    edge = np.multiply(z, width)
    ok &= uz < edge
    np.multiply(z, height, out=edge)
    ok &= vz < edge
    keep = np.flatnonzero(ok)
    return keep, uz[keep], vz[keep], z[keep]


def _affine_row(P: np.ndarray, row: np.ndarray, t: float) -> np.ndarray:
    """``row . P + t`` over the columns of ``P (3, n) float32``, in one output buffer and one temporary."""
    out = np.multiply(P[0], np.float32(row[0]))
    tmp = np.multiply(P[1], np.float32(row[1]))
    out += tmp
    np.multiply(P[2], np.float32(row[2]), out=tmp)
    out += tmp
    out += np.float32(t)
    return out


def depth_filter(v: FrameView, K: Intrinsics, cfg: FusionConfig) -> FrameView:
    """The points of ``v`` within ``depth_tolerance_m`` of the nearest point on their z-buffer cell."""
    if not len(v.idx):
        return v
    vis = visible(v.uv[:, 0], v.uv[:, 1], v.Xc[:, 2], K, cfg)
    return FrameView(v.idx[vis], v.uv[vis], v.Xc[vis])


def visible(u: np.ndarray, v: np.ndarray, z: np.ndarray, K: Intrinsics, cfg: FusionConfig) -> np.ndarray:
    """Indices of the points ``(u, v)`` [px] at depth ``z`` [m] within ``depth_tolerance_m`` of the nearest
    point on their z-buffer cell of ``zbuffer_cell_px``."""
    c = cfg.zbuffer_cell_px
    cols = (K.width + c - 1) // c
    inv = np.float32(1.0 / c)
    cell = (v * inv).astype(np.int32) * cols + (u * inv).astype(np.int32)
    zmin = np.full(cols * ((K.height + c - 1) // c), np.inf, z.dtype)  # same dtype: ufunc.at's fast path
    np.minimum.at(zmin, cell, z)
    return np.flatnonzero(z <= zmin[cell] + z.dtype.type(cfg.depth_tolerance_m))


def quantised_logodds(confidence: np.ndarray, cfg: FusionConfig) -> np.ndarray:
    """``round(log(s / (1 - s)) / quantum)`` of the clamped confidences ``s`` (Eq. 11), as int64."""
    s = np.clip(np.asarray(confidence, np.float64), cfg.min_confidence, cfg.max_confidence)
    return np.rint(np.log(s / (1.0 - s)) / cfg.logodds_quantum).astype(np.int64)


def box_members(v: FrameView, boxes: np.ndarray, K: Intrinsics, cfg: FusionConfig, constrain: bool,
                by_column: np.ndarray, column_sorted: np.ndarray) -> list[np.ndarray]:
    """Rows of ``v`` inside each 2D box ``(x1, y1, x2, y2)`` [px] of ``boxes (B, 4)`` and, with ``constrain``,
    inside its 3D box (Eq. 7-10), one array per box. ``by_column`` sorts the rows by their pixel column
    ``floor(u)`` and ``column_sorted`` holds the sorted columns (:func:`pixel_columns`), so a box reads the strip
    of its columns and tests u exactly (in float64, as a search of the sorted u would). Every box is tested at
    once over the concatenation of their strips, with each box's bounds in the dtype a test of one box
    against Python floats takes (float32 for the float32 ``v``, :class:`FrameView`). A box's rows come in
    column order; what is made of them (a median, boolean marks, exact integer sums) does not depend on their
    order."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    n = len(b)
    if n == 0:
        return []
    x1, y1, x2, y2 = b.T
    f32 = v.uv.dtype.type
    # each box's strip of columns, searched in the columns' own dtype
    lo, hi = (np.clip(np.floor(x).astype(np.int64), -1, K.width).astype(column_sorted.dtype) for x in (x1, x2))
    first = np.searchsorted(column_sorted, lo, "left")
    length = np.maximum(np.searchsorted(column_sorted, hi, "right") - first, 0)
    box = np.repeat(np.arange(n), length)
    strip = by_column[np.arange(int(length.sum())) + np.repeat(first - (np.cumsum(length) - length), length)]
    u = v.uv[strip, 0].astype(np.float64)
    vv = v.uv[strip, 1]
    keep = (u >= x1[box]) & (u <= x2[box]) & (vv >= y1.astype(f32)[box]) & (vv <= y2.astype(f32)[box])
    rows, box = strip[keep], box[keep]
    if constrain and len(rows):
        rows, box = _inside_3d(v, rows, box, b, K, cfg)
    return np.split(rows, np.cumsum(np.bincount(box, minlength=n))[:-1])


def _inside_3d(v: FrameView, rows: np.ndarray, box: np.ndarray, b: np.ndarray, K: Intrinsics, cfg: FusionConfig
               ) -> tuple[np.ndarray, np.ndarray]:
    """The ``rows`` (of boxes ``box``, ascending) inside their box's 3D box: the depth is the median depth of the
    rows in the box's central ``box_centre_fraction`` (no central row: no row kept), the box's width and height
    at that depth, its depth extent the width or ``min_box_depth_m``."""
    n = len(b)
    f32 = v.uv.dtype.type
    x1, y1, x2, y2 = b.T
    w, h = x2 - x1, y2 - y1
    f = cfg.box_centre_fraction / 2
    cu, cv = (x1 + x2) / 2, (y1 + y2) / 2
    uv = v.uv[rows]
    central = (np.abs(uv[:, 0] - cu.astype(f32)[box]) <= (f * w).astype(f32)[box]) & \
        (np.abs(uv[:, 1] - cv.astype(f32)[box]) <= (f * h).astype(f32)[box])
    zc, has = _segment_median(v.Xc[rows[central], 2], box[central], n)
    w3, h3 = zc * w / K.fx, zc * h / K.fy
    d3 = np.maximum(w3, cfg.min_box_depth_m)
    xc, yc = zc * (cu - K.cx) / K.fx, zc * (cv - K.cy) / K.fy
    X = v.Xc[rows]
    fx = X.dtype.type
    inside = has[box] & (np.abs(X[:, 0] - xc.astype(fx)[box]) <= (w3 / 2).astype(fx)[box]) & \
        (np.abs(X[:, 1] - yc.astype(fx)[box]) <= (h3 / 2).astype(fx)[box]) & \
        (np.abs(X[:, 2] - zc.astype(fx)[box]) <= (d3 / 2).astype(fx)[box])
    return rows[inside], box[inside]


def _segment_median(values: np.ndarray, seg: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.median`` of the ``values`` of each segment ``seg`` in ``range(n)`` (float64 of the values' dtype's
    median: the middle value, or the mean of the two middle ones in that dtype) and which segments have any."""
    count = np.bincount(seg, minlength=n)
    order = np.lexsort((values, seg))
    s = values[order]
    start = np.cumsum(count) - count
    has = count > 0
    mid = start + count // 2
    out = np.zeros(n, np.float64)
    odd = has & (count % 2 == 1)
    even = has & ~odd
    out[odd] = s[mid[odd]]
    pair = (s[mid[even] - 1] + s[mid[even]]) / s.dtype.type(2)
    out[even] = pair
    return out, has


def pixel_columns(v: FrameView, K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """``(order, sorted)``: the rows of ``v`` by pixel column ``floor(u)`` (a stable radix sort of 16-bit
    columns) and their sorted columns."""
    ui = np.clip(v.uv[:, 0].astype(np.int64), 0, K.width - 1).astype(np.int16 if K.width < 2 ** 15 else np.int64)
    order = np.argsort(ui, kind="stable")
    return order, ui[order]


def frame_evidence(v: FrameView, masks: Masks, boxes: np.ndarray, scores: np.ndarray, K: Intrinsics,
                   cfg: FusionConfig, steps: Steps, columns: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The log-odds one frame adds: ``(rows (m,), column (m,) 0 wood / 1 leaf / 2 fruit, increment (m,) int64)``
    over the rows of ``v``; ``columns`` its :func:`pixel_columns` when known (the fusion variants of one view
    share them)."""
    ui = np.clip(v.uv[:, 0].astype(np.int64), 0, K.width - 1)
    vi = np.clip(v.uv[:, 1].astype(np.int64), 0, K.height - 1)
    cls = masks.cls[vi, ui]
    conf = masks.confidence[vi, ui]
    rows, cols, inc = [], [], []
    in_box = np.zeros(len(cls), bool)
    if len(boxes):
        by_column, column_sorted = pixel_columns(v, K) if columns is None else columns
        fruit_px = cls == MapClass.FRUIT
        box_inc = quantised_logodds(scores, cfg)
        for j, r in enumerate(box_members(v, boxes, K, cfg, steps.box_constraint, by_column, column_sorted)):
            if cfg.box_mask == "fruit_pixels":
                r = r[fruit_px[r]]
            in_box[r] = True
            rows.append(r)
            cols.append(np.full(len(r), N_FUSED - 1, np.int64))
            inc.append(np.full(len(r), box_inc[j], np.int64))
    pixel = (cls == MapClass.WOOD) | (cls == MapClass.LEAF)
    if cfg.pixel_fruit:
        pixel |= cls == MapClass.FRUIT
    if cfg.box_excludes_pixels:
        pixel &= ~in_box
    px = np.flatnonzero(pixel)
    rows.insert(0, px)
    cols.insert(0, cls[px].astype(np.int64) - 1)
    inc.insert(0, quantised_logodds(conf[px], cfg))
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(inc)


@dataclass(frozen=True)
class Partial:
    """Summed evidence of some frames: ``idx (k,)`` map points touched, ``logodds (k, 3)`` in quanta,
    ``n_obs (k,)`` frames that saw each point, ``frames`` fused. The sums are exact integers kept in the
    smallest of int32 and int64 that holds them (a partition's sums fit int32; :func:`reduce` adds in int64)."""

    idx: np.ndarray
    logodds: np.ndarray
    n_obs: np.ndarray
    frames: int

    @classmethod
    def empty(cls) -> Partial:
        return cls(np.zeros(0, np.int64), np.zeros((0, N_FUSED), np.int64), np.zeros(0, np.int64), 0)


def accumulate(seen: list[np.ndarray], hits: list[tuple[np.ndarray, np.ndarray, np.ndarray]], frames: int,
               n_points: int | None = None) -> Partial:
    """The sums of per-frame evidence: ``seen`` map indices per frame (each point at most once a frame),
    ``hits`` ``(idx, column, increment)``; ``n_points`` the map's size (default: the largest index seen + 1).

    Counted over the span of map indices the partition saw (a bincount from the smallest to the largest, no
    sort of the indices seen): the map is in voxel-key order, so a stretch of frames sees a stretch of it, and
    the count no longer sweeps the whole map once a partition (full paper-lite block: 33.5 M points, 75 ms a
    sweep, against 9 ms for 2 M indices over their span). The increments are summed by a float64 bincount,
    exact for integers (every partial sum is far below 2^53: an increment is at most
    ``log(max_confidence / (1 - max_confidence)) / logodds_quantum``, about 2e5, per observation)."""
    all_seen = np.concatenate(seen) if seen else np.zeros(0, np.int64)
    if n_points is None:
        n_points = int(all_seen.max()) + 1 if len(all_seen) else 0
    lo = int(all_seen.min()) if len(all_seen) else 0
    count = np.bincount(all_seen - lo)
    del all_seen
    span_idx = np.flatnonzero(count)
    n_obs = count[span_idx].astype(np.int32)  # frames of one partition
    idx = span_idx + lo
    L = np.zeros((len(idx), N_FUSED), np.int32)
    if hits:
        count[span_idx] = np.arange(len(idx))  # the span's counts become each touched point's row in the partial
        hi = np.concatenate([h[0] for h in hits]) - lo  # every hit is a point the partition saw
        flat = count[hi] * N_FUSED + np.concatenate([h[1] for h in hits])
        hv = np.concatenate([h[2] for h in hits]).astype(np.float64)
        sums = np.rint(np.bincount(flat, weights=hv, minlength=len(idx) * N_FUSED)).reshape(-1, N_FUSED)
        L = sums.astype(np.int32 if not len(sums) or np.abs(sums).max() < 2 ** 31 else np.int64)
    return Partial(idx.astype(np.int32 if n_points < 2 ** 31 else np.int64), L, n_obs, frames)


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
