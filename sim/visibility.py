"""Per-frame apple boxes and visibility from the renderer's z-buffer.

For every apple whose sphere projects into the image:

- the **visible box** is the bounding box of the pixels where that apple won the
  z-buffer (outer pixel edges), what an annotator draws around the visible part;
- the **full box** is the exact extent of the whole projected sphere (tangent
  planes through the camera centre), ignoring occlusion and the image border;
- ``total_px`` counts the pixel centres whose rays hit the unoccluded sphere,
  including those beyond the image border, so ``visibility = visible_px /
  total_px`` drops both for occlusion and for truncation (MOTChallenge's sense);
- ``labelled`` applies the annotation rule (:class:`sim.params.TruthParams`):
  enough of the apple visible, enough pixels, a box not thinner than a few px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.camera import CameraModel
from sim.params import TruthParams


@dataclass(frozen=True)
class FrameBoxes:
    """Boxes of one frame, one entry per apple in view (sorted by apple index)."""

    apple: np.ndarray
    vis_box: np.ndarray
    """``(M, 4)`` x1, y1, x2, y2 of the visible pixels (NaN when none) [px]"""
    full_box: np.ndarray
    """``(M, 4)`` extent of the whole projected sphere [px]"""
    uv: np.ndarray
    """``(M, 2)`` projected centre [px]"""
    depth: np.ndarray
    """``(M,)`` centre depth [m]"""
    visible_px: np.ndarray
    total_px: np.ndarray
    visibility: np.ndarray
    labelled: np.ndarray


def _tangent_extent(a: np.ndarray, c: np.ndarray, r: np.ndarray, f: float, pc: float) -> tuple[np.ndarray, ...]:
    """Image extent ``[lo, hi]`` along one axis of spheres at (lateral ``a``, depth ``c``) with radius ``r``."""
    dist = np.sqrt(a * a + c * c)
    th0 = np.arctan2(a, c)
    al = np.arcsin(np.clip(r / dist, 0, 1))
    lo = np.tan(np.clip(th0 - al, -1.55, 1.55)) * f + pc
    hi = np.tan(np.clip(th0 + al, -1.55, 1.55)) * f + pc
    return lo, hi


def frame_boxes(apple_buf: np.ndarray, cam: CameraModel, T_wc: np.ndarray, centres: np.ndarray,
                radii: np.ndarray, candidates: np.ndarray, rule: TruthParams) -> FrameBoxes:
    """Boxes and visibility of ``candidates`` (apple indices near the camera) and of every apple rendered.

    ``apple_buf (H * W,)`` holds the apple index of each pixel (-1 elsewhere); ``T_wc`` is the true pose.
    """
    W, H = cam.width, cam.height
    pix = np.flatnonzero(apple_buf >= 0)
    ids = apple_buf[pix]
    order = np.argsort(ids, kind="stable")
    ids, pix = ids[order], pix[order]
    seen, first, vcount = np.unique(ids, return_index=True, return_counts=True)
    cand = np.union1d(np.asarray(candidates, np.int64), seen)
    R, t = T_wc[:3, :3], T_wc[:3, 3]
    Xc = (centres[cand] - t) @ R
    r = radii[cand]
    front = Xc[:, 2] > 1.01 * r
    cand, Xc, r = cand[front], Xc[front], r[front]
    x1, x2 = _tangent_extent(Xc[:, 0], Xc[:, 2], r, cam.fx, cam.cx)
    y1, y2 = _tangent_extent(Xc[:, 1], Xc[:, 2], r, cam.fy, cam.cy)
    overlap = (x2 > -0.5) & (x1 < W - 0.5) & (y2 > -0.5) & (y1 < H - 0.5)
    has_px = np.isin(cand, seen)
    keep = overlap | has_px
    cand, Xc, r, x1, x2, y1, y2 = cand[keep], Xc[keep], r[keep], x1[keep], x2[keep], y1[keep], y2[keep]
    m = len(cand)

    # unoccluded pixel count: test every pixel centre inside each full box against its sphere
    c0, c1 = np.ceil(x1).astype(np.int64), np.floor(x2).astype(np.int64)
    r0, r1 = np.ceil(y1).astype(np.int64), np.floor(y2).astype(np.int64)
    w = np.maximum(c1 - c0 + 1, 0)
    h = np.maximum(r1 - r0 + 1, 0)
    n = w * h
    total = np.zeros(m, np.int64)
    if n.sum():
        owner = np.repeat(np.arange(m), n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        cols = c0[owner] + k % np.maximum(w[owner], 1)
        rows = r0[owner] + k // np.maximum(w[owner], 1)
        d = np.stack([(cols - cam.cx) / cam.fx, (rows - cam.cy) / cam.fy, np.ones(len(cols))], 1)
        X = Xc[owner]
        proj = np.einsum("nc,nc->n", X, d)
        miss2 = np.einsum("nc,nc->n", X, X) - proj ** 2 / np.einsum("nc,nc->n", d, d)
        inside = (miss2 <= r[owner] ** 2) & (proj > 0)
        total = np.bincount(owner, weights=inside, minlength=m).astype(np.int64)

    vis_box = np.full((m, 4), np.nan, np.float32)
    visible = np.zeros(m, np.int64)
    if len(seen):
        col = pix % W
        row = pix // W
        at = np.searchsorted(cand, seen)
        visible[at] = vcount
        vis_box[at, 0] = np.minimum.reduceat(col, first) - 0.5
        vis_box[at, 2] = np.maximum.reduceat(col, first) + 0.5
        vis_box[at, 1] = np.minimum.reduceat(row, first) - 0.5
        vis_box[at, 3] = np.maximum.reduceat(row, first) + 0.5
    # the sphere mesh is inscribed, so the rendered area can only fall short of the analytic one
    total = np.maximum(total, visible)
    vis = np.where(total > 0, visible / np.maximum(total, 1), 0.0).astype(np.float32)
    bw = vis_box[:, 2] - vis_box[:, 0]
    bh = vis_box[:, 3] - vis_box[:, 1]
    labelled = (visible >= rule.min_visible_px) & (vis >= rule.min_visibility) \
        & (np.nan_to_num(bw) >= rule.min_box_side_px) & (np.nan_to_num(bh) >= rule.min_box_side_px)
    uv = cam.project(Xc)
    return FrameBoxes(apple=cand, vis_box=vis_box, full_box=np.stack([x1, y1, x2, y2], 1).astype(np.float32),
                      uv=uv.astype(np.float32), depth=Xc[:, 2].astype(np.float32), visible_px=visible.astype(np.int32),
                      total_px=total.astype(np.int32), visibility=vis, labelled=labelled)
