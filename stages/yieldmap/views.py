"""The size views of every apple: its largest boxes, with the camera geometry each was seen from.

For apple k and observing frame i the landmark in camera coordinates is
``p_ik = R_i^T (X_k - C_i)`` (x right, y down, z = depth along the optical axis)
with ``C_i`` the camera centre and ``R_i`` the camera-to-ENU rotation of the
refined pose. The ``top`` views with the largest box area ``w h`` among those
with depth ``>= min_depth`` whose box stays ``border_px`` clear of the image
border are kept, padded into fixed-width arrays so the radius and its Monte Carlo
are vectorised over apples. (Ranking by smallest depth instead of box area is an
option: see ``SizeConfig.rank_by``.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from stages.common.poses import Poses


@dataclass(frozen=True)
class SizeViews:
    """Padded per-apple view arrays, shape ``(N, top)``; ``valid`` marks real entries.

    ``w_px``/``h_px``: box width/height [px]; ``cam_m``: ``(N, top, 3)`` the
    landmark in that camera's optical frame [m]; ``rot``: ``(N, top, 3, 3)`` that
    camera's ENU-to-camera rotation ``R^T``, so a landmark displacement ``dX``
    moves ``cam_m`` by ``rot @ dX``.
    """

    w_px: np.ndarray
    h_px: np.ndarray
    cam_m: np.ndarray
    rot: np.ndarray
    valid: np.ndarray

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
               image_size: tuple[int, int] | None = None, border_px: float = 0.0) -> SizeViews:
    """The ``top`` largest views of each landmark ``track_id[k]`` at ``xyz[k]`` (ENU m), from refined ``poses``.

    ``rank_by="box"`` ranks views by box area ``w h`` (largest first), ``"depth"`` by landmark depth (closest first).
    With ``image_size = (width, height)`` [px], views whose box (centred on the observation) reaches within
    ``border_px`` of the image border are dropped.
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

    shape = (n, top)
    if n == 0:
        return SizeViews(np.zeros(shape), np.zeros(shape), np.zeros(shape + (3,)), np.zeros(shape + (3, 3)),
                         np.zeros(shape, bool))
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
    w, h = w[idx], h[idx]
    rot = np.swapaxes(cams.R_wc[prow], 1, 2)  # ENU -> camera
    cam = cams.to_camera(xyz[lm], prow).reshape(-1, 3)
    front = cam[:, 2] >= min_depth_m
    lm, w, h, cam, rot = lm[front], w[front], h[front], cam[front], rot[front]

    # rank views of each landmark, largest box (or closest) first, and keep the first `top`
    rank_order = np.lexsort((-(w * h) if rank_by == "box" else cam[:, 2], lm))
    lm, w, h, cam, rot = lm[rank_order], w[rank_order], h[rank_order], cam[rank_order], rot[rank_order]
    start = np.searchsorted(lm, np.arange(n))
    slot = np.arange(len(lm)) - start[lm]
    sel = slot < top
    out_w, out_h = np.zeros(shape), np.zeros(shape)
    out_c, out_r = np.zeros(shape + (3,)), np.zeros(shape + (3, 3))
    valid = np.zeros(shape, bool)
    r, c = lm[sel], slot[sel]
    out_w[r, c], out_h[r, c], out_c[r, c], out_r[r, c] = w[sel], h[sel], cam[sel], rot[sel]
    valid[r, c] = True
    return SizeViews(out_w, out_h, out_c, out_r, valid)
