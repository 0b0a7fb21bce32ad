"""Trees along the rows: placed at the tree spacing when the layout gives none, and apples assigned to them.

Placement (per row): with ``s`` the apples' arc length along the row line and
``L`` the tree spacing, the phase of the planting is the angle of the circular
mean of ``2 pi s / L``: apples hang around trunks, so their positions modulo the
spacing concentrate near the trunk positions. Trees stand at
``s = phase + k L`` for every ``k`` whose tree lies within the row's extent
(half a spacing beyond each end), including trees that carry no fruit. The
mean resultant length ``R`` in [0, 1] says how clearly apples cluster by tree;
with ``R`` near 0 (a continuous fruit wall) the phase is arbitrary and trees are
equal row segments of length ``L``.

No phantom trees: on inferred rows (whose line spans their fruit, which hangs
up to half a spacing beyond the end trunks) a slot at a row's end is a tree
only when it holds at least ``end_share`` of the row's median apples per
occupied slot; every slot between the first and the last tree is kept, so a
fruitless tree inside a row is present with zero; an inferred row without any
fruit (a gap row) gets no trees. Rows from a layout line span
their trunks: every slot within half a spacing of the line is a tree. Limits:
assumes a regular spacing along each row; a fruitless tree at a row's end is
not seen without a layout.
"""

from __future__ import annotations

import math

import numpy as np

from stages.yieldmap.polyline import point_at
from stages.yieldmap.rows import RowSet, TreeSet


def place_trees(rows: RowSet, apple_row: np.ndarray, along_m: np.ndarray, spacing_m: float,
                end_share: float = 0.25) -> TreeSet:
    """Trees at ``spacing_m`` along every row of ``rows`` given apples' row index and arc length [m]."""
    ids, row_idx, names, pts = [], [], [], []
    concentration = {}
    lengths = rows.lengths_m
    for r in range(rows.n):
        s = along_m[apple_row == r]
        if rows.source == "inferred" and not len(s):
            continue  # an inferred row without fruit (a gap in the numbering): its trees are unknown
        if len(s):
            ang = 2.0 * math.pi * s / spacing_m
            c, sn = float(np.mean(np.cos(ang))), float(np.mean(np.sin(ang)))
            phase = (math.atan2(sn, c) % (2.0 * math.pi)) * spacing_m / (2.0 * math.pi)
            concentration[rows.names[r]] = math.hypot(c, sn)
        else:
            phase = 0.5 * spacing_m
        k0 = math.ceil((-0.5 * spacing_m - phase) / spacing_m)
        k1 = math.floor((lengths[r] + 0.5 * spacing_m - phase) / spacing_m)
        pos = phase + spacing_m * np.arange(k0, k1 + 1)
        if rows.source == "inferred" and len(s) and len(pos):
            pos = _trim_ends(pos, s, spacing_m, end_share)
        if len(pos) == 0:  # a row shorter than one spacing still holds one tree
            pos = np.array([0.5 * lengths[r]])
        xy = point_at(rows.lines[r], pos)
        rid = int(rows.row_id[r])
        for j in range(len(pos)):
            ids.append(rid * 10000 + j + 1)
            names.append(f"{rid}-{j + 1}")
        row_idx.append(np.full(len(pos), r))
        pts.append(xy)
    xy = np.concatenate(pts) if pts else np.zeros((0, 2))
    return TreeSet(np.array(ids, np.int64), np.concatenate(row_idx) if row_idx else np.zeros(0, np.int64), names,
                   xy, "inferred", {"spacing_m": spacing_m, "clustering_R": concentration})


def _trim_ends(pos: np.ndarray, s: np.ndarray, spacing_m: float, end_share: float) -> np.ndarray:
    """The slots ``pos`` from the first to the last whose apples (those nearest to it) reach ``end_share`` of the
    median count of the occupied slots."""
    slot = np.clip(np.round((s - pos[0]) / spacing_m).astype(np.int64), 0, len(pos) - 1)
    count = np.bincount(slot, minlength=len(pos))
    ok = np.flatnonzero(count >= end_share * np.median(count[count > 0]))
    return pos[ok[0]:ok[-1] + 1]


def assign_trees(trees: TreeSet, apple_row: np.ndarray, apple_xy: np.ndarray,
                 max_distance_m: float | None) -> np.ndarray:
    """Index into ``trees`` of every apple's nearest tree on its own row (-1: no row, no tree, or too far)."""
    out = np.full(len(apple_row), -1, np.int64)
    if trees.n == 0:
        return out
    for r in np.unique(apple_row[apple_row >= 0]):
        t = np.flatnonzero(trees.row_index == r)
        a = np.flatnonzero(apple_row == r)
        if len(t) == 0:
            continue
        d = np.linalg.norm(apple_xy[a, None, :] - trees.xy[None, t, :], axis=-1)
        k = np.argmin(d, axis=1)
        ok = np.ones(len(a), bool) if max_distance_m is None else d[np.arange(len(a)), k] <= max_distance_m
        out[a[ok]] = t[k[ok]]
    return out
