"""Identity-based evaluation: which true apple each landmark is, from the twin's truth boxes (evaluation only).

Every observation (a tracked box in one frame) is given the true apple whose truth box in that frame overlaps
it most, at an IoU of at least ``min_iou`` (else no apple). The truth boxes are every apple's visible-part box
in every frame it has a rendered pixel in (:func:`read_visible_boxes`), not only the rows the annotation rule
puts in the MOTChallenge truth (:func:`read_boxes`): a box on an apple that is 15 % visible in a frame is on
that apple. A landmark is the apple that most of its observations are on ("none" counts as a candidate: a
landmark whose observations are mostly on no apple at all is *spurious*). Then, per true apple:

- *recall*: the share of visible apples (labelled in at least ``min_visible_frames`` frames) with at least
  one landmark;
- *duplicates*: every landmark of an apple after its first (the one with most observations on it), split by
  the row side it was seen from: the *same pass* (the first landmark's side: a broken or a doubled track) or
  the row's *other side* (the pass along the next corridor). A landmark's side is the majority side of the
  camera centres of its observations against the apple's true row centre line;
- *position error*: the first landmark of each apple to the apple's true centre;
- *cross-side distance*: for apples with landmarks from both sides, the distance between each side's first
  landmark (what the two passes disagree by).

Unlike the nearest-neighbour matching of :func:`stages.yieldmap.evaluate._matched`, no landmark is given an
apple for being close to it: a second landmark of an apple is counted as such however far it lies.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np
import pyarrow as pa

NONE = -1
"""apple index of an observation or landmark on no labelled apple"""


@dataclass(frozen=True)
class Boxes:
    """Labelled truth boxes ``(B,)`` sorted by frame: frame id, apple index into the truth apples, corners [px]."""

    frame_id: np.ndarray
    apple: np.ndarray
    xyxy: np.ndarray


def _boxes(apple_ids: np.ndarray, frame_id: np.ndarray, apple_id: np.ndarray, xyxy: np.ndarray) -> Boxes:
    """Truth boxes of known apples (``apple_id`` found in ``apple_ids``, indexed like it), sorted by frame."""
    order = np.argsort(apple_ids)
    pos = np.clip(np.searchsorted(apple_ids[order], apple_id), 0, max(len(apple_ids) - 1, 0))
    known = apple_ids[order][pos] == apple_id if len(apple_ids) else np.zeros(len(apple_id), bool)
    s = np.argsort(frame_id[known], kind="stable")
    return Boxes(frame_id[known][s], order[pos[known]][s], xyxy[known][s])


def read_boxes(truth: Path, apple_ids: np.ndarray) -> Boxes:
    """The considered rows of the truth folder's MOT file, apples indexed like ``apple_ids``."""
    from schemas.ground_truth import truth_path
    from stages.common.mot import read_mot_truth

    a = read_mot_truth(truth_path(truth, "mot_gt"))
    xyxy = np.column_stack([a[:, 2], a[:, 3], a[:, 2] + a[:, 4], a[:, 3] + a[:, 5]])
    # MOT frame = frame_id + 1, MOT id = apple_id + 1
    return _boxes(apple_ids, a[:, 0].astype(np.int64) - 1, a[:, 1].astype(np.int64) - 1, xyxy)


def read_visible_boxes(truth: Path, apple_ids: np.ndarray) -> Boxes:
    """The visible-part box of every true apple in every frame it has a rendered pixel in (the truth folder's
    ``boxes`` table, labelled by the annotation rule or not), apples indexed like ``apple_ids``. An apple the
    rule leaves out of the MOT truth in a frame (under 20 % visible, or small) is still that apple: a landmark
    on it is a real apple's, not a spurious one."""
    from schemas.ground_truth import read_truth

    b = read_truth(truth, "boxes")
    col = lambda c: b.column(c).to_numpy(zero_copy_only=False)
    xyxy = np.column_stack([col(c).astype(np.float64) for c in ("x1_px", "y1_px", "x2_px", "y2_px")])
    seen = np.isfinite(xyxy[:, 0])  # null corners: no pixel of the apple is visible in that frame
    return _boxes(apple_ids, col("frame_id").astype(np.int64)[seen], col("apple_id").astype(np.int64)[seen],
                  xyxy[seen])


def observation_apples(boxes: Boxes, frame_id: np.ndarray, xyxy: np.ndarray, min_iou: float) -> np.ndarray:
    """Apple index ``(M,)`` of each observation box ``xyxy (M, 4)`` [px] in frame ``frame_id (M,)``: the truth
    box of its frame with the largest IoU, if at least ``min_iou``; else :data:`NONE`."""
    if not len(boxes.apple):
        return np.full(len(frame_id), NONE, np.int64)
    best = best_boxes(boxes.frame_id, boxes.xyxy, frame_id, xyxy, min_iou)
    return np.where(best >= 0, boxes.apple[np.maximum(best, 0)], NONE).astype(np.int64)


def best_boxes(table_frame: np.ndarray, table_xyxy: np.ndarray, frame_id: np.ndarray, xyxy: np.ndarray,
               min_iou: float) -> np.ndarray:
    """Row ``(M,)`` of the table (``table_frame (T,)`` ascending, ``table_xyxy (T, 4)`` [px]) holding, in the same
    frame as each box ``xyxy (M, 4)`` of frame ``frame_id (M,)``, the box of largest IoU with it, if at least
    ``min_iou`` (ties: the later row); else -1."""
    lo = np.searchsorted(table_frame, frame_id, "left")
    n = np.searchsorted(table_frame, frame_id, "right") - lo
    obs = np.repeat(np.arange(len(frame_id)), n)
    cand = np.repeat(lo - np.r_[0, np.cumsum(n)[:-1]], n) + np.arange(int(n.sum()))
    a, b = xyxy[obs], table_xyxy[cand]
    iw = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = iw * ih
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.nan_to_num(inter / (area(a) + area(b) - inter))
    out = np.full(len(frame_id), -1, np.int64)
    # the best candidate per box: sort by (box, iou) and keep each box's last
    order = np.lexsort((iou, obs))
    last = np.r_[obs[order][1:] != obs[order][:-1], True] if len(order) else np.zeros(0, bool)
    sel = order[last]
    ok = iou[sel] >= min_iou
    out[obs[sel][ok]] = cand[sel][ok]
    return out


def majority(labels: np.ndarray, seg: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The most frequent label ``(n,)`` of each segment ``seg (M,)`` (ties: the smaller label; empty segments:
    :data:`NONE`) and the share of the segment's entries that carry it."""
    out, share = np.full(n, NONE, np.int64), np.full(n, np.nan)
    if not len(labels):
        return out, share
    pairs, count = np.unique(np.stack([seg, labels], 1), axis=0, return_counts=True)
    order = np.lexsort((pairs[:, 1], -count, pairs[:, 0]))  # per segment: most votes first, then smaller label
    first = np.r_[True, pairs[order][1:, 0] != pairs[order][:-1, 0]]
    win = order[first]
    total = np.bincount(seg, minlength=n)
    out[pairs[win, 0]] = pairs[win, 1]
    share[pairs[win, 0]] = count[win] / total[pairs[win, 0]]
    return out, share


def row_side(cam_xy: np.ndarray, lines: list[np.ndarray], row: np.ndarray) -> np.ndarray:
    """+1 / -1 ``(M,)``: on which side of row ``row (M,)``'s centre line (``(2, 2)`` start, end [m]) each camera
    centre ``cam_xy (M, 2)`` lies (0 on the line)."""
    s = np.array([ln[0] for ln in lines])[row]
    d = np.array([ln[1] - ln[0] for ln in lines])[row]
    r = cam_xy - s
    return np.sign(d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0]).astype(np.int64)


@dataclass(frozen=True)
class Labelled:
    """Landmarks ``(N,)``: their true apple (:data:`NONE`: spurious), its share of their observations, their
    observation count on it and the row side they were seen from (0: no observation with a pose)."""

    apple: np.ndarray
    share: np.ndarray
    votes: np.ndarray
    side: np.ndarray


def label_landmarks(boxes: Boxes, observations: pa.Table, landmark_ids: np.ndarray, cam: dict[int, np.ndarray],
                    truth_row: np.ndarray, lines: list[np.ndarray], min_iou: float) -> Labelled:
    """Each landmark's true apple by majority over its observations, and its row side.

    ``observations``: schemas.landmarks.OBSERVATIONS with ``track_id`` the landmark id; ``cam``: frame id ->
    camera centre ``(3,)`` [m, run ENU]; ``truth_row``: each true apple's index into ``lines``.
    """
    col = {c: observations.column(c).to_numpy(zero_copy_only=False) for c in
           ("track_id", "frame_id", "u_px", "v_px", "w_px", "h_px")}
    n = len(landmark_ids)
    order = np.argsort(landmark_ids)
    pos = np.clip(np.searchsorted(landmark_ids[order], col["track_id"]), 0, max(n - 1, 0))
    known = (landmark_ids[order][pos] == col["track_id"]) if n else np.zeros(len(pos), bool)
    seg = order[pos[known]]
    c = {k: v[known].astype(np.float64) for k, v in col.items() if k != "track_id"}
    fid = c["frame_id"].astype(np.int64)
    xyxy = np.column_stack([c["u_px"] - c["w_px"] / 2, c["v_px"] - c["h_px"] / 2,
                            c["u_px"] + c["w_px"] / 2, c["v_px"] + c["h_px"] / 2])
    obs_apple = observation_apples(boxes, fid, xyxy, min_iou)
    apple, share = majority(obs_apple, seg, n)
    votes = np.zeros(n, np.int64)
    on = apple[seg] == obs_apple
    np.add.at(votes, seg[on], 1)
    side = np.zeros(n, np.int64)
    has_cam = np.array([f in cam for f in fid.tolist()], bool)
    lab = apple[seg] != NONE
    use = has_cam & lab
    if use.any():
        xy = np.stack([cam[f][:2] for f in fid[use].tolist()])
        s = row_side(xy, lines, truth_row[apple[seg[use]]])
        # majority labels are >= 0 (NONE marks an empty segment): vote on s + 1 in {0, 1, 2}
        vote, _ = majority(s + 1, seg[use], n)
        side = np.where(vote == NONE, 0, vote - 1)
    return Labelled(apple, share, votes, side)


def first_per_apple(lab: Labelled) -> np.ndarray:
    """Landmark rows ``(N,)``: True for the first landmark of its apple (most votes, then lowest row)."""
    rows = np.flatnonzero(lab.apple != NONE)
    order = rows[np.lexsort((rows, -lab.votes[rows], lab.apple[rows]))]
    first = np.zeros(len(lab.apple), bool)
    if len(order):
        a = lab.apple[order]
        first[order[np.r_[True, a[1:] != a[:-1]]]] = True
    return first


def summarise(lab: Labelled, xyz: np.ndarray, truth_xyz: np.ndarray, visible: np.ndarray, min_iou: float) -> dict:
    """The ``identity`` section of the evaluation (schemas.reports.yield_summary.Identity)."""
    n = len(lab.apple)
    first = first_per_apple(lab)
    on = lab.apple != NONE
    dup = on & ~first
    first_of = np.full(len(truth_xyz), -1, np.int64)
    first_of[lab.apple[first]] = np.flatnonzero(first)
    same = dup & (lab.side == lab.side[first_of[np.where(on, lab.apple, 0)]])
    found = np.zeros(len(truth_xyz), bool)
    found[lab.apple[on]] = True
    err = np.linalg.norm(xyz[first] - truth_xyz[lab.apple[first]], axis=1)
    cross = cross_side_distances(lab, xyz)
    share = lambda k: float(k / n) if n else None
    q = lambda v, p: float(np.percentile(v, p)) if len(v) else None
    n_vis = int(visible.sum())
    return {
        "box_iou": min_iou, "landmarks": n, "visible_apples": n_vis, "apples_found": int((found & visible).sum()),
        "recall": float((found & visible).sum() / n_vis) if n_vis else None,
        "landmarks_on_apples": int(on.sum()), "landmarks_on_rarely_seen": int((first & ~visible[lab.apple]).sum()),
        "duplicates": int(dup.sum()), "duplicates_share": share(int(dup.sum())),
        "duplicates_same_pass": int(same.sum()), "duplicates_other_side": int((dup & ~same).sum()),
        "spurious": int((~on).sum()), "spurious_share": share(int((~on).sum())),
        "majority_share_median": q(lab.share[np.isfinite(lab.share)], 50),
        "position_error_median_m": q(err, 50), "position_error_p90_m": q(err, 90),
        "cross_side_apples": len(cross), "cross_side_distance_median_m": q(cross, 50),
    }


VISIBILITY_BINS = (0.0, 0.5, 0.8, 1.0)
"""edges of the split by an apple's largest visible fraction [1] (the last bin includes 1)"""
SIZE_VIEW_BINS = (0, 3, 6, 11)
"""lower edges of the split by a landmark's size views (the last bin is open)"""


def _bin_errors(err: np.ndarray, labels: list[str], which: np.ndarray) -> list[dict]:
    """Pairs, mean |error| and mean error [mm] of ``err`` in each bin ``which`` indexes into ``labels``."""
    out = []
    for i, name in enumerate(labels):
        e = err[which == i]
        out.append({"bin": name, "pairs": len(e), "radius_mae_mm": float(np.mean(np.abs(e))) if len(e) else None,
                    "radius_bias_mm": float(np.mean(e)) if len(e) else None})
    return out


def radius_errors(lab: Labelled, apples, truth) -> dict:
    """Radius and mass errors of each true apple's first landmark against that apple (the ``radius_by_identity``
    section, schemas.reports.yield_summary.IdentityRadius). ``apples``: the map's apples
    (:class:`stages.yieldmap.evaluate.MapApples`, landmark order as ``lab``); ``truth``: the twin's apples
    (:class:`stages.yieldmap.evaluate.Truth`)."""
    first = np.flatnonzero(first_per_apple(lab))
    true = lab.apple[first]
    dr = apples.radius_m[first] * 1000.0 - truth.radius_mm[true]
    dm = (apples.mass_kg[first] - truth.mass_kg[true]) * 1000.0
    mean = lambda v: float(np.mean(v)) if len(v) else None
    vis = np.clip(np.searchsorted(VISIBILITY_BINS, truth.max_visibility[true], "right") - 1, 0,
                  len(VISIBILITY_BINS) - 2)
    vis_labels = [f"[{a:g}, {b:g}{']' if i == len(VISIBILITY_BINS) - 2 else ')'}"
                  for i, (a, b) in enumerate(pairwise(VISIBILITY_BINS))]
    out = {"pairs": len(first), "radius_mae_mm": mean(np.abs(dr)), "radius_bias_mm": mean(dr),
           "radius_median_abs_mm": float(np.median(np.abs(dr))) if len(dr) else None,
           "mass_mae_g": mean(np.abs(dm)), "mass_bias_g": mean(dm),
           "by_max_visibility": _bin_errors(dr, vis_labels, vis), "by_size_views": [], "by_radius_source": []}
    if apples.n_size_views is not None:
        nv = np.searchsorted(SIZE_VIEW_BINS, apples.n_size_views[first], "right") - 1
        nv_labels = [f"[{a}, {b})" for a, b in pairwise(SIZE_VIEW_BINS)] + [f">= {SIZE_VIEW_BINS[-1]}"]
        out["by_size_views"] = _bin_errors(dr, nv_labels, nv)
    if apples.radius_source is not None:
        names = sorted(set(apples.radius_source[first].tolist()))
        out["by_radius_source"] = _bin_errors(dr, names, np.searchsorted(names, apples.radius_source[first]))
    return out


def cross_side_distances(lab: Labelled, xyz: np.ndarray) -> np.ndarray:
    """For apples with landmarks from both row sides: the distance between each side's first landmark [m]
    (landmarks without a finite point take no part)."""
    rows = np.flatnonzero((lab.apple != NONE) & (lab.side != 0) & np.isfinite(xyz).all(1))
    order = rows[np.lexsort((rows, -lab.votes[rows], lab.side[rows], lab.apple[rows]))]
    key = np.stack([lab.apple[order], lab.side[order]], 1)
    head = order[np.r_[True, (key[1:] != key[:-1]).any(1)]] if len(order) else order
    a = lab.apple[head]
    both = np.flatnonzero(np.r_[a[1:] == a[:-1], False])
    return np.linalg.norm(xyz[head[both]] - xyz[head[both + 1]], axis=1)


__all__ = ["NONE", "SIZE_VIEW_BINS", "VISIBILITY_BINS", "Boxes", "Labelled", "cross_side_distances",
           "first_per_apple", "label_landmarks", "majority", "observation_apples", "radius_errors", "read_boxes", "read_visible_boxes", "row_side", "summarise"]
