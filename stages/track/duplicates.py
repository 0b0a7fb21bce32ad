"""Two live tracks on one apple: finding them as they happen, and folding the younger's rows into the older.

A second track starts on an apple that already has one when the first has drifted a few pixels off
it at a query frame (a detector that boxes one apple twice, a flow that lagged): both then follow
the apple, and each becomes a landmark. Two distinct apples can overlap in one image, but the moving
camera parts them by parallax, while two tracks of the same apple stay together.
:class:`DuplicateWatch` measures, for every pair of visible tracks whose centres lie within the
duplicate radius, how far the camera has moved since they came together; a pair that has stayed
together longer than two apples could, is one apple, and the tracker keeps the older identity.

:func:`fold_merged` rewrites the rows a tracker emitted once tracking is over: the younger's rows take
the older's id, and where both have a row in a frame the better one stays (visible before not
visible, detected before propagated, then the older's own).
"""

from __future__ import annotations

import numpy as np

from stages.track.assign import pairwise_distance
from stages.track.rows import TrackRows


class DuplicateWatch:
    """For every pair of visible tracks ``(older id, younger id)`` that has stayed within the duplicate
    radius, the camera baseline [m] covered since they came together.

    Two distinct apples can overlap in one image when one hides behind the other along the viewing ray;
    the camera's motion parts them, the faster the nearer they are and the further apart in depth. Two
    apples ``sep`` apart in depth at depth ``z`` separate in the image by ``f B sep / (z (z + sep))``
    after a camera translation ``B`` across the ray. A pair is folded once ``B`` is long enough for two
    apples ``sep_m`` apart to have parted by the radius: ``B >= r z (z + sep) / (f sep)``, ``z`` the
    pair's larger depth. The criterion is in metres, not frames, so it holds at any frame rate and
    resolution.
    """

    def __init__(self, radius_px: float, fx_px: float, sep_m: float):
        self.radius = float(radius_px)
        self.fx = float(fx_px)
        self.sep = float(sep_m)
        self._base: dict[tuple[int, int], float] = {}

    def update(self, ids: np.ndarray, centre: np.ndarray, visible: np.ndarray, depth: np.ndarray,
               baseline_m: float) -> list[tuple[int, int]]:
        """Add this frame's camera translation across the optical axis ``baseline_m`` [m] to every close
        pair of visible tracks (centres ``(n, 2)`` [px], depths ``(n,)`` [m]); returns the pairs
        ``(i_older, i_younger)`` (indices into ``ids``) that are now due, closest first, each track in at
        most one pair. A pair that parts, or a track that is not visible, starts again from zero;
        ``sep_m`` 0 disables the watch."""
        if self.sep <= 0:
            return []
        vi = np.flatnonzero(visible)
        d = pairwise_distance(centre[vi], centre[vi])
        a, b = np.nonzero(np.triu(d <= self.radius, k=1))
        base: dict[tuple[int, int], float] = {}
        due: list[tuple[float, int, int]] = []
        for p, q in zip(vi[a].tolist(), vi[b].tolist()):
            # ids grow with birth order: the smaller id is the older track
            i, j = (p, q) if ids[p] < ids[q] else (q, p)
            key = (int(ids[i]), int(ids[j]))
            B = self._base.get(key, 0.0) + float(baseline_m)
            base[key] = B
            z = float(max(depth[i], depth[j]))
            if np.isfinite(z) and B >= self.radius * z * (z + self.sep) / (self.fx * self.sep):
                due.append((float(np.hypot(*(centre[i] - centre[j]))), i, j))
        self._base = base
        out, used = [], set()
        for _, i, j in sorted(due):
            if i not in used and j not in used:
                out.append((i, j))
                used.update((i, j))
        return out


def resolve(merged: dict[int, int]) -> dict[int, int]:
    """Final id of every merged id, following chains (a track folded into one folded later itself)."""
    out = {}
    for y in merged:
        t = merged[y]
        seen = {y}
        while t in merged and t not in seen:
            seen.add(t)
            t = merged[t]
        out[y] = t
    return out


def fold_merged(rows: TrackRows, merged: dict[int, int]) -> TrackRows:
    """``rows`` with every merged (younger) id replaced by the id it joined, one row per track and frame."""
    if not merged or not len(rows):
        return rows
    final = resolve(merged)
    src = np.fromiter(final.keys(), np.int64)
    dst = np.fromiter(final.values(), np.int64)
    order = np.argsort(src)
    src, dst = src[order], dst[order]
    pos = np.clip(np.searchsorted(src, rows.track_id), 0, len(src) - 1)
    hit = src[pos] == rows.track_id
    new_id = np.where(hit, dst[pos], rows.track_id)
    # per (track, frame) the best row first: visible, detected, the survivor's own
    key = np.lexsort((hit, ~rows.detected, ~rows.visible, rows.frame_id, new_id))
    nid, fid = new_id[key], rows.frame_id[key]
    first = np.ones(len(key), bool)
    first[1:] = (nid[1:] != nid[:-1]) | (fid[1:] != fid[:-1])
    keep = key[first]
    return rows.take(keep).with_ids(new_id[keep])
