"""The size views of every apple: its largest boxes, with the camera geometry each was seen from.

For apple k and observing frame i the landmark in camera coordinates is
``p_ik = R_i^T (X_k - C_i)`` (x right, y down, z = depth along the optical axis)
with ``C_i`` the camera centre and ``R_i`` the camera-to-ENU rotation of the
refined pose. The ``top`` views with the largest box area ``w h`` among those
with depth ``>= min_depth`` whose box stays ``border_px`` clear of the image
border are kept, padded into fixed-width arrays so the radius and its Monte Carlo
are vectorised over apples. (Ranking by smallest depth instead of box area is an
option: see ``SizeConfig.rank_by``.)

Two more rules keep boxes that do not show the fruit's outline out. On the calibration twin (seed 1, colour
detector; ``python -m bench.sizing calib``, per inlier view of a landmark on a true apple, ln of the view radius
over the true radius, mean +- sd):

- *measured views only*: a tracker's propagated box (no detection in that frame) is an earlier frame's box
  moved by the flow, not a measurement of this frame; it is most often an apple the detector lost behind a
  leaf (-0.192 +- 0.268 against +0.013 +- 0.240 for detected boxes);
- *no touching boxes*: a box that touches or overlaps another tracked box of the same frame (within
  ``touch_gap_px``) is a cluster's merged box or one cut by its neighbour (+0.089 +- 0.232 against
  -0.094 +- 0.249 for the others; 37 % of the views). An apple whose every view touches another keeps them
  (its size is still measured, not imputed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from stages.common.poses import Poses


@dataclass(frozen=True)
class SizeViews:
    """Padded per-apple view arrays, shape ``(N, T)`` (``T <= top``: the most views any apple keeps); ``valid``
    marks real entries.

    ``w_px``/``h_px``: box width/height [px]; ``cam_m``: ``(N, T, 3)`` the
    landmark in that camera's optical frame [m]; ``rot``: ``(N, T, 3, 3)`` that
    camera's ENU-to-camera rotation ``R^T``, so a landmark displacement ``dX``
    moves ``cam_m`` by ``rot @ dX``.
    """

    w_px: np.ndarray
    h_px: np.ndarray
    cam_m: np.ndarray
    rot: np.ndarray
    valid: np.ndarray
    score: np.ndarray | None = None
    """``(N, T)`` detector score of each view's box (NaN: unknown); None when no tracks were given"""

    @property
    def depth_m(self) -> np.ndarray:
        return self.cam_m[..., 2]

    @property
    def axis(self) -> np.ndarray:
        """``(N, top, 3)`` optical axis of each view's camera in ENU (a displacement dX changes depth by axis . dX)."""
        return self.rot[..., 2, :]

    @property
    def n_views(self) -> np.ndarray:
        return self.valid.sum(axis=1)


def size_views(track_id: np.ndarray, xyz: np.ndarray, observations: pa.Table, poses: pa.Table, *, top: int,
               inliers_only: bool, min_depth_m: float, rank_by: str = "box",
               image_size: tuple[int, int] | None = None, border_px: float = 0.0,
               score: np.ndarray | None = None, touch_gap_px: float | None = None) -> SizeViews:
    """The ``top`` largest views of each landmark ``track_id[k]`` at ``xyz[k]`` (ENU m), from refined ``poses``.

    ``rank_by="box"`` ranks views by box area ``w h`` (largest first), ``"depth"`` by landmark depth (closest first).
    With ``image_size = (width, height)`` [px], views whose box (centred on the observation) reaches within
    ``border_px`` of the image border are dropped. ``score`` ``(M,)`` per observation (:func:`observation_scores`):
    observations with a NaN score (propagated boxes) are dropped and the kept views carry theirs. With
    ``touch_gap_px``, views whose box comes within that distance of another observation's box in the same frame
    are dropped, except for landmarks left with no other view.
    """
    n = len(track_id)
    obs_tid = observations.column("track_id").to_numpy()
    obs_fid = observations.column("frame_id").to_numpy()
    w = observations.column("w_px").to_numpy().astype(np.float64)
    h = observations.column("h_px").to_numpy().astype(np.float64)
    keep = np.isfinite(w) & np.isfinite(h) & (w > 0) & (h > 0)
    if image_size is not None:
        u = observations.column("u_px").to_numpy().astype(np.float64)
        v = observations.column("v_px").to_numpy().astype(np.float64)
        width, height = image_size
        keep &= ((u - w / 2 >= border_px) & (u + w / 2 <= width - border_px)
                 & (v - h / 2 >= border_px) & (v + h / 2 <= height - border_px))
    if inliers_only:
        keep &= observations.column("inlier").to_numpy(zero_copy_only=False)
    if score is not None:
        keep &= np.isfinite(score)
    touch = touching(observations, touch_gap_px) if touch_gap_px is not None else np.zeros(len(w), bool)

    shape = (n, top)
    if n == 0:
        return SizeViews(np.zeros(shape), np.zeros(shape), np.zeros(shape + (3,)), np.zeros(shape + (3, 3)),
                         np.zeros(shape, bool), None if score is None else np.zeros(shape))
    # landmark row of every observation (observations of unknown landmarks are dropped)
    order = np.argsort(track_id, kind="stable")
    pos = np.clip(np.searchsorted(track_id[order], obs_tid), 0, n - 1)
    lm = order[pos]
    keep &= track_id[lm] == obs_tid

    # pose row of every observation (frames without a finite pose give no view)
    cams = Poses.from_table(poses)
    prow, has_pose = cams.rows(obs_fid)
    keep &= has_pose

    idx = np.flatnonzero(keep)
    lm, prow = lm[idx], prow[idx]
    w, h, touch = w[idx], h[idx], touch[idx]
    sc = score[idx] if score is not None else np.full(len(idx), np.nan)
    rot = np.swapaxes(cams.R_wc[prow], 1, 2)  # ENU -> camera
    cam = cams.to_camera(xyz[lm], prow).reshape(-1, 3)
    front = cam[:, 2] >= min_depth_m
    lm, w, h, cam, rot, sc, touch = lm[front], w[front], h[front], cam[front], rot[front], sc[front], touch[front]
    # touching views only for landmarks that have no other
    free = np.bincount(lm[~touch], minlength=n)
    use = ~touch | (free[lm] == 0)
    lm, w, h, cam, rot, sc = lm[use], w[use], h[use], cam[use], rot[use], sc[use]

    # rank views of each landmark, largest box (or closest) first, and keep the first `top`
    rank_order = np.lexsort((-(w * h) if rank_by == "box" else cam[:, 2], lm))
    lm, w, h, cam, rot, sc = (lm[rank_order], w[rank_order], h[rank_order], cam[rank_order], rot[rank_order],
                              sc[rank_order])
    start = np.searchsorted(lm, np.arange(n))
    slot = np.arange(len(lm)) - start[lm]
    sel = slot < top
    # the padded width is the most views any landmark keeps (a generous ``top`` costs nothing downstream)
    shape = (n, int(slot[sel].max()) + 1 if sel.any() else 1)
    out_w, out_h = np.zeros(shape), np.zeros(shape)
    out_c, out_r = np.zeros(shape + (3,)), np.zeros(shape + (3, 3))
    out_s = np.full(shape, np.nan)
    valid = np.zeros(shape, bool)
    r, c = lm[sel], slot[sel]
    out_w[r, c], out_h[r, c], out_c[r, c], out_r[r, c], out_s[r, c] = w[sel], h[sel], cam[sel], rot[sel], sc[sel]
    valid[r, c] = True
    return SizeViews(out_w, out_h, out_c, out_r, valid, out_s if score is not None else None)


def observation_scores(observations: pa.Table, tracks: pa.Table) -> np.ndarray:
    """Detector score ``(M,)`` of every observation's box in its frame, from the track row of that box
    (schemas.perception.TRACKS): the row with the same ``(track_id, frame_id)``, or, for an observation of a
    landmark that refinement merged from several tracks (it carries the merged id), the row of its frame with the
    same centre ``(u_px, v_px)``; NaN where that box was propagated, not detected, or no row has it."""
    detected = np.asarray(tracks.column("source").to_numpy(zero_copy_only=False) == "detected")
    trk_score = np.where(detected, tracks.column("score").to_numpy(zero_copy_only=False).astype(np.float64), np.nan)
    out = np.full(observations.num_rows, np.nan)
    found = np.zeros(observations.num_rows, bool)
    for cols in (("track_id", "frame_id"), ("frame_id", "u_px", "v_px")):
        row = _lookup(_keys(tracks, cols), _keys(observations, cols))
        new = ~found & (row >= 0)
        out[new] = trk_score[row[new]]
        found |= new
    return out


def _keys(table: pa.Table, cols: tuple[str, ...]) -> np.ndarray:
    """The rows of ``table`` as one structured key array over ``cols`` (floats compared by their float32 bits)."""
    arrays = [table.column(c).to_numpy() for c in cols]
    arrays = [a.astype(np.float32).view(np.int32) if a.dtype.kind == "f" else a.astype(np.int64) for a in arrays]
    key = np.empty(len(arrays[0]), dtype=[(c, a.dtype) for c, a in zip(cols, arrays)])
    for c, a in zip(cols, arrays):
        key[c] = a
    return key


def _lookup(table_keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Row of ``table_keys`` equal to each ``query`` key (the first such row), -1 where none is."""
    if not len(table_keys):
        return np.full(len(query), -1, np.int64)
    order = np.argsort(table_keys, kind="stable")
    pos = np.clip(np.searchsorted(table_keys[order], query), 0, len(order) - 1)
    return np.where(table_keys[order][pos] == query, order[pos], -1)


def touching(observations: pa.Table, gap_px: float) -> np.ndarray:
    """``(M,)`` True where an observation's box comes within ``gap_px`` [px] of another observation's box in the
    same frame (boxes centred on ``u_px, v_px`` with size ``w_px`` by ``h_px``)."""
    fid = observations.column("frame_id").to_numpy()
    u, v, w, h = (observations.column(c).to_numpy().astype(np.float64) for c in ("u_px", "v_px", "w_px", "h_px"))
    order = np.argsort(fid, kind="stable")
    f = fid[order]
    start = np.searchsorted(f, f, "left")
    count = np.searchsorted(f, f, "right") - start
    # every ordered pair (i, j) of distinct observations of one frame, in the frame-sorted order
    i = np.repeat(np.arange(len(f)), count)
    j = np.repeat(start, count) + (np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count))
    pair = i != j
    i, j = order[i[pair]], order[j[pair]]
    near = ((np.abs(u[i] - u[j]) <= (w[i] + w[j]) / 2 + gap_px) & (np.abs(v[i] - v[j]) <= (h[i] + h[j]) / 2 + gap_px))
    out = np.zeros(len(fid), bool)
    out[i[near]] = True
    return out
