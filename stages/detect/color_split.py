"""Splitting blush blobs into fruit: distance-transform peaks as inscribed circles, one box per circle.

Touching fruit merge into one blob of the mask, but each keeps its own maximum of the distance
transform (the centre of its inscribed circle). A peak is one fruit unless it lies inside the
inscribed circle of a stronger peak. Each fruit's box is the extent of its blob within a disc of a
few inscribed radii around the peak (so a neighbouring fruit or an attached red branch is cut off),
and its shape is summarised by features the score uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.detect.color_mask import ellipse

FEATURES = ("redness", "fill", "ring", "aspect")
"""per-candidate features from the mask, in the column order of :attr:`Candidates.features`"""

_CHUNK = 32


@dataclass(frozen=True)
class Candidates:
    """Fruit candidates in working-image pixels.

    ``boxes (K, 4)``: ``x1, y1, x2, y2`` [px]; ``features (K, 4)``: mean relative redness of the
    blob inside the disc, disc fill (blob pixels / disc area), ring occupancy (the blob's pixels in
    the surrounding ring / ring pixels inside the image), box aspect (short side / long side).
    """

    boxes: np.ndarray
    features: np.ndarray

    @classmethod
    def empty(cls) -> Candidates:
        return cls(np.zeros((0, 4)), np.zeros((0, len(FEATURES))))


def fruit_peaks(mask: np.ndarray, min_radius: float, separation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres ``(x, y)`` [px] and inscribed radii [px] of the fruit in ``mask``, strongest first.

    Peaks are local maxima of the Euclidean distance transform in a 5x5 window with radius at least
    ``min_radius``; a peak within ``separation`` times the radius of a stronger kept peak is dropped.
    """
    import cv2

    dt = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
    peak = dt >= cv2.dilate(dt, ellipse(5))
    peak &= dt >= min_radius
    xs, ys = _nonzero(peak)
    r = dt[ys, xs].astype(np.float64)
    order = np.lexsort((xs, ys, -r))
    xs, ys, r = xs[order], ys[order], r[order]
    # inside[i, j]: peak j lies within the suppression circle of the stronger peak i
    d2 = (xs[:, None] - xs[None, :]) ** 2 + (ys[:, None] - ys[None, :]) ** 2
    inside = np.triu(d2 < (separation * r[:, None]) ** 2, 1)
    keep = np.ones(len(r), bool)
    for i in np.flatnonzero(inside.any(1)):
        if keep[i]:
            keep &= ~inside[i]
    return xs[keep], ys[keep], r[keep]


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns and rows of the true pixels of a boolean image, in row-major order (``cv2.findNonZero``,
    a few times faster than ``np.nonzero`` on a sparse image)."""
    import cv2

    p = cv2.findNonZero(mask.view(np.uint8))
    if p is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    p = p.reshape(-1, 2).astype(np.intp)
    return p[:, 0], p[:, 1]


def fruit_candidates(mask: np.ndarray, rel: np.ndarray, xs: np.ndarray, ys: np.ndarray, r: np.ndarray, *,
                     grow: float, ring_outer: float) -> Candidates:
    """One candidate per peak: box and features from the peak's blob inside its disc.

    The disc radius is ``grow * r + 1`` (the +1 covers the half-pixel quantisation of the distance
    transform), the ring reaches ``ring_outer`` times that. Vectorised over peaks in chunks of
    similar size: each chunk gathers a square window around every peak at once.
    """
    import cv2

    if not len(r):
        return Candidates.empty()
    _, blobs = cv2.connectedComponents(mask, connectivity=8)
    blob = blobs[ys, xs]
    disc = grow * r + 1.0
    outer = ring_outer * disc
    boxes = np.zeros((len(r), 4))
    feats = np.zeros((len(r), len(FEATURES)))
    order = np.argsort(outer, kind="stable")
    for start in range(0, len(order), _CHUNK):
        idx = order[start:start + _CHUNK]
        b, f = _window_stats(blobs, rel, xs[idx], ys[idx], blob[idx], disc[idx], outer[idx])
        boxes[idx], feats[idx] = b, f
    return Candidates(boxes, feats)


def _window_stats(blobs, rel, xs, ys, blob, disc, outer):
    """Boxes ``(k, 4)`` and features ``(k, 4)`` of ``k`` peaks from one ``(k, 2s + 1, 2s + 1)`` gather."""
    h, w = blobs.shape
    s = int(np.ceil(outer.max()))
    off = np.arange(-s, s + 1)
    yy = ys[:, None, None] + off[None, :, None]
    xx = xs[:, None, None] + off[None, None, :]
    inside = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
    # one flat index gathers both images (a quarter of the cost of indexing with two arrays)
    flat = np.clip(yy, 0, h - 1) * w + np.clip(xx, 0, w - 1)
    same = (blobs.ravel().take(flat) == blob[:, None, None]) & inside
    rr = (off[:, None] ** 2 + off[None, :] ** 2)[None].astype(np.float64)
    in_disc = rr <= (disc ** 2)[:, None, None]
    ring = inside & ~in_disc & (rr <= (outer ** 2)[:, None, None])
    sel = same & in_disc
    area = sel.sum((1, 2))
    cols, rows = sel.any(1), sel.any(2)
    x0 = off[np.argmax(cols, 1)]
    x1 = off[len(off) - 1 - np.argmax(cols[:, ::-1], 1)] + 1
    y0 = off[np.argmax(rows, 1)]
    y1 = off[len(off) - 1 - np.argmax(rows[:, ::-1], 1)] + 1
    boxes = np.stack([xs + x0, ys + y0, xs + x1, ys + y1], 1).astype(np.float64)
    bw, bh = x1 - x0, y1 - y0
    redness = np.where(sel, rel.ravel().take(flat), 0.0).sum((1, 2)) / np.maximum(area, 1)
    fill = area / (np.pi * disc ** 2)
    occupancy = (same & ring).sum((1, 2)) / np.maximum(ring.sum((1, 2)), 1)
    aspect = np.minimum(bw, bh) / np.maximum(np.maximum(bw, bh), 1)
    return boxes, np.stack([redness, fill, occupancy, aspect], 1)
