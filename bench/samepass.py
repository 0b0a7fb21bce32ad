"""Why an apple gets a second landmark from the same pass, and why a landmark lies on no apple (issue 11).

Reads a synthetic run's stored artifacts (``detect.detections``, ``refine.landmarks_refined``,
``refine.observations_refined``, ``refine.poses_refined``) and the twin's truth (evaluation only: the truth
is read here, never by a stage), labels every landmark by box identity as the product's evaluation does
(:mod:`stages.yieldmap.identity`), and gives every same-pass duplicate and every spurious landmark one cause:

same-pass duplicates (the duplicate ``D`` against the apple's first landmark ``F``):

- ``split_detections``: in a frame both see, both boxes are on the apple and both are detections: the
  detector boxed one apple twice;
- ``split_propagated``: both on the apple in a shared frame, one box only propagated by the flow: a track
  coasted beside the detected one (a birth within the match radius, or a box that drifted);
- ``together_other``: seen in one frame, but never both on the apple there (a box on a neighbour);
- ``break_unseen``: never in one frame, and the apple is labelled in no frame of the gap between them (it
  was hidden or out of view): a re-association problem;
- ``break_missed``: labelled in the gap but no detection on it there: the detector lost it;
- ``break_detected``: detected in the gap, yet a new track took over: an association problem;

spurious landmarks (most observations on no labelled box):

- ``unlabelled_apple``: most observations overlap an apple that the annotation rule leaves out (under 20 %
  visible, fewer than 12 px): a real but barely visible apple;
- ``apple_edge``: most observations overlap a labelled apple box, but below the identity IoU (a box on a
  fragment, or spanning two apples);
- ``background``: most observations touch no apple (a leaf, a branch, a trunk).

missed apples (visible, no landmark: as the product's evaluation counts them), by what became of the detector's boxes on them (a detection whose box
has IoU >= 0.5 with the apple's truth box in its frame):

- ``detected_under_min_views``: detected in fewer frames than a track needs to be triangulated (5);
- ``never_tracked``: detected often enough, but most of those detections are in no track (below the
  tracker's birth score, or within the duplicate radius of a live track); the detections' scores are
  summarised;
- ``in_another_landmark``: most are observations of a landmark of another apple (or of no apple);
- ``not_triangulated``: most are in tracks that triangulate rejected;
- ``dropped_by_refine``: most are in triangulated tracks whose observations refine left out.

For each spurious landmark the apple most of its observations overlap (any truth box with a visible part) is
named too: when that apple has a landmark of its own, the spurious one is in effect a duplicate; when it is
a visible apple without one, the landmark is a find that the labelling rule does not credit.

Several runs are scored side by side (each from its own ``data/artifacts/RUN``, or ``--artifacts DIR/RUN``).
``--variants`` also reruns detect and track (only when the variant changes them) -> triangulate -> refine ->
yieldmap of each run in this process, with its config plus the variant's fields, against ``stored`` (the
config as it is, rerun the same way, so the comparison is like for like).

``--separability`` asks whether two boxes of one apple in a frame can be told from the boxes of two
neighbouring apples by their overlap, centre distance or score (:func:`separability`).

    python -m bench.samepass calib [demo] [--artifacts DIR] [--separability] [--variants stored 'r25={"track": {"points":
        {"duplicate_radius_px": 25}}}'] [--json out.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from bench.run_inputs import refine_lidar_inputs

ROOT = Path(__file__).resolve().parents[1]
DUP_CAUSES = ("split_detections", "split_propagated", "together_other", "break_unseen", "break_missed",
              "break_detected")
SPURIOUS_CAUSES = ("unlabelled_apple", "apple_edge", "background")
MISSED_CAUSES = ("detected_under_min_views", "never_tracked", "in_another_landmark", "not_triangulated",
                 "dropped_by_refine")
MIN_VIEWS = 5
"""frames a track needs for its landmark (``triangulate.min_views``, the run configs' value)"""


@dataclass(frozen=True)
class Run:
    """One run's stored tables and its truth, with every landmark labelled."""

    art: Path
    landmark_id: np.ndarray
    obs: dict
    """observation columns: track_id, frame_id, xyxy (M, 4), apple (M,) label of the box, detected (M,)"""
    lab: object
    boxes: object
    """labelled truth boxes (stages.yieldmap.identity.Boxes)"""
    all_boxes: dict
    """every truth box with a visible part: frame_id, apple (index into truth), xyxy, labelled"""
    det: dict
    """detections: frame_id, xyxy, score"""
    truth: object
    evaluation: dict
    """the yield summary's evaluation section"""
    tracks: dict | None = None
    """track rows: track_id, frame_id, xyxy; and ``triangulated``, the track ids triangulate kept"""
    found: np.ndarray | None = None
    """truth apples with a landmark as the product's evaluation labels them (boxes of the visible parts)"""


def _cols(t: pa.Table, names) -> dict:
    return {c: t.column(c).to_numpy(zero_copy_only=False) for c in names}


def _xyxy(c: dict) -> np.ndarray:
    return np.column_stack([c["u_px"] - c["w_px"] / 2, c["v_px"] - c["h_px"] / 2,
                            c["u_px"] + c["w_px"] / 2, c["v_px"] + c["h_px"] / 2])


def load(run: str, artifacts: Path = ROOT / "data" / "artifacts") -> Run:
    """The stored run ``artifacts/run`` labelled against its twin's truth."""
    art = artifacts / run
    tables = {k: pq.read_table(art / stage / f"{k}.parquet") for stage, k in
              (("refine", "landmarks_refined"), ("refine", "observations_refined"), ("refine", "poses_refined"),
               ("detect", "detections"))}
    ys = json.loads(next((art / "yieldmap").rglob("yield_summary.json")).read_text())
    return label(art, tables, ys["evaluation"], pq.read_table(art / "track" / "tracks.parquet"),
                 pq.read_table(art / "triangulate" / "landmarks_init.parquet"))


def label(art: Path, tables: dict[str, pa.Table], evaluation: dict, tracks: pa.Table | None = None,
          landmarks_init: pa.Table | None = None) -> Run:
    """A run's landmarks (``tables``: landmarks_refined, observations_refined, poses_refined, detections)
    labelled by box identity against the truth of the run folder ``art``, as its ``evaluation`` was; with the
    run's ``tracks`` and triangulated ``landmarks_init``, the missed apples can be diagnosed too."""
    from schemas.reports.georef import GeorefReport
    from stages.common.frames import RunFrames
    from stages.yieldmap import identity as idn
    from stages.yieldmap.evaluate import read_truth_in_run_frame

    truth_dir = art / "simulate" / "work" / "truth"
    geo = GeorefReport.model_validate(json.loads((art / "georef" / "georef.json").read_text()))
    frames = RunFrames.from_origin(geo.origin, geo.crs_epsg)
    t = read_truth_in_run_frame(truth_dir, frames, evaluation["min_visible_frames"])
    min_iou = evaluation["identity"]["box_iou"]
    obs_t, poses = tables["observations_refined"], tables["poses_refined"]
    ids = tables["landmarks_refined"].column("track_id").to_numpy()
    cam = dict(zip(poses.column("frame_id").to_numpy().tolist(),
                   np.stack([poses.column(c).to_numpy() for c in ("x_m", "y_m", "z_m")], 1)))
    boxes = idn.read_boxes(truth_dir, t.apple_id)
    lab = idn.label_landmarks(boxes, obs_t, ids, cam, t.row, t.lines, min_iou)
    o = _cols(obs_t, ("track_id", "frame_id", "u_px", "v_px", "w_px", "h_px"))
    oxy = _xyxy(o)
    dc = _cols(tables["detections"], ("frame_id", "x1_px", "y1_px", "x2_px", "y2_px", "score"))
    dxy = np.column_stack([dc["x1_px"], dc["y1_px"], dc["x2_px"], dc["y2_px"]]).astype(np.float64)
    obs = {"track_id": o["track_id"], "frame_id": o["frame_id"].astype(np.int64), "xyxy": oxy,
           "apple": idn.observation_apples(boxes, o["frame_id"].astype(np.int64), oxy, min_iou),
           "detected": _is_detection(o["frame_id"], oxy, dc["frame_id"], dxy)}
    tb = pq.read_table(truth_dir / "boxes.parquet")
    tc = _cols(tb, ("frame_id", "apple_id", "x1_px", "y1_px", "x2_px", "y2_px", "labelled"))
    seen = np.isfinite(tc["x1_px"].astype(np.float64))
    order = np.argsort(t.apple_id)
    apple = order[np.searchsorted(t.apple_id[order], tc["apple_id"])]
    s = np.argsort(tc["frame_id"][seen], kind="stable")
    all_boxes = {"frame_id": tc["frame_id"][seen][s], "apple": apple[seen][s],
                 "xyxy": np.column_stack([tc[k][seen] for k in ("x1_px", "y1_px", "x2_px", "y2_px")])[s],
                 "labelled": tc["labelled"][seen][s].astype(bool)}
    shown = idn.label_landmarks(idn.read_visible_boxes(truth_dir, t.apple_id), obs_t, ids, cam, t.row, t.lines,
                                min_iou)
    found = np.zeros(len(t.apple_id), bool)
    found[shown.apple[shown.apple != idn.NONE]] = True
    trk = None
    if tracks is not None and landmarks_init is not None:
        tcol = _cols(tracks, ("track_id", "frame_id", "x1_px", "y1_px", "x2_px", "y2_px"))
        trk = {"track_id": tcol["track_id"], "frame_id": tcol["frame_id"].astype(np.int64),
               "xyxy": np.column_stack([tcol[k] for k in ("x1_px", "y1_px", "x2_px", "y2_px")]).astype(np.float64),
               "triangulated": np.unique(landmarks_init.column("track_id").to_numpy())}
    return Run(art, ids, obs, lab, boxes, all_boxes, {"frame_id": dc["frame_id"], "xyxy": dxy,
                                                                         "score": dc["score"]}, t, evaluation, trk, found)


def _is_detection(fid: np.ndarray, xyxy: np.ndarray, det_fid: np.ndarray, det_xyxy: np.ndarray) -> np.ndarray:
    """True where an observation box is a detection box of its frame (a refreshed row takes the detection's
    centre and size, so the two agree to float32 rounding: within 0.01 px)."""
    key = np.lexsort((det_fid,))
    df, dx = det_fid[key], det_xyxy[key]
    lo, hi = np.searchsorted(df, fid, "left"), np.searchsorted(df, fid, "right")
    out = np.zeros(len(fid), bool)
    for i in np.flatnonzero(hi > lo):
        out[i] = bool((np.abs(dx[lo[i]:hi[i]] - xyxy[i]).max(axis=1) < 0.01).any())
    return out


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU ``(n, m)`` of boxes ``a (n, 4)`` and ``b (m, 4)``."""
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.nan_to_num(inter / (area(a)[:, None] + area(b)[None, :] - inter))


def _rows_of(run: Run) -> dict[int, np.ndarray]:
    tid = run.obs["track_id"]
    order = np.argsort(tid, kind="stable")
    u, start = np.unique(tid[order], return_index=True)
    return dict(zip(u.tolist(), np.split(order, start[1:])))


def duplicate_causes(run: Run) -> list[dict]:
    """One record per same-pass duplicate: the apple, both landmark ids, the cause (see the module docstring),
    the frame gap and, for seen-together pairs, the two boxes' IoU in the first shared frame on the apple."""
    from stages.yieldmap.identity import NONE

    lab = run.lab
    rows_of = _rows_of(run)
    out = []
    for a in np.unique(lab.apple[lab.apple != NONE]).tolist():
        members = np.flatnonzero(lab.apple == a)
        members = members[np.lexsort((members, -lab.votes[members]))]
        f = members[0]
        for d in members[1:]:
            if lab.side[d] != lab.side[f]:
                continue
            out.append({"apple": int(a), "first": int(run.landmark_id[f]), "dup": int(run.landmark_id[d]),
                        **_pair_cause(run, a, rows_of[int(run.landmark_id[f])], rows_of[int(run.landmark_id[d])])})
    return out


def _pair_cause(run: Run, apple: int, rf: np.ndarray, rd: np.ndarray) -> dict:
    o = run.obs
    ff, fd = o["frame_id"][rf], o["frame_id"][rd]
    shared = np.intersect1d(ff, fd)
    if len(shared):
        on_f = rf[np.isin(ff, shared) & (o["apple"][rf] == apple)]
        on_d = rd[np.isin(fd, shared) & (o["apple"][rd] == apple)]
        both = np.intersect1d(o["frame_id"][on_f], o["frame_id"][on_d])
        if not len(both):
            return {"cause": "together_other", "shared_frames": len(shared), "gap": 0}
        i = on_f[o["frame_id"][on_f] == both[0]][0]
        j = on_d[o["frame_id"][on_d] == both[0]][0]
        det_both = [bool(o["detected"][on_f[o["frame_id"][on_f] == g][0]]
                         and o["detected"][on_d[o["frame_id"][on_d] == g][0]]) for g in both]
        cause = "split_detections" if any(det_both) else "split_propagated"
        return {"cause": cause, "shared_frames": len(shared), "gap": 0,
                "iou": round(float(_iou(o["xyxy"][i:i + 1], o["xyxy"][j:j + 1])[0, 0]), 3),
                "frames_both_detected": int(sum(det_both))}
    lo, hi = (ff.max(), fd.min()) if ff.max() < fd.min() else (fd.max(), ff.min())
    gap = np.arange(lo + 1, hi) if hi > lo + 1 else np.zeros(0, np.int64)
    b = run.boxes
    in_gap = np.isin(b.frame_id, gap) & (b.apple == apple)
    if not in_gap.any():
        return {"cause": "break_unseen", "gap": int(hi - lo)}
    det = run.det
    hit = 0
    for g, box in zip(b.frame_id[in_gap], b.xyxy[in_gap]):
        m = det["frame_id"] == g
        if m.any() and (_iou(box[None], det["xyxy"][m]) >= 0.1).any():
            hit += 1
    cause = "break_detected" if hit else "break_missed"
    return {"cause": cause, "gap": int(hi - lo), "labelled_in_gap": int(in_gap.sum()), "detected_in_gap": hit}


def spurious_causes(run: Run, min_iou: float) -> list[dict]:
    """One record per spurious landmark: its id, observations, the cause (see the module docstring) and
    the share of its detected observations."""
    from stages.yieldmap.identity import NONE

    rows_of = _rows_of(run)
    ab = run.all_boxes
    out = []
    for k in np.flatnonzero(run.lab.apple == NONE):
        r = rows_of[int(run.landmark_id[k])]
        best_lab, best_unlab = np.zeros(len(r)), np.zeros(len(r))
        under = np.full(len(r), NONE)
        for n, i in enumerate(r):
            fid = run.obs["frame_id"][i]
            lo, hi = np.searchsorted(ab["frame_id"], fid, "left"), np.searchsorted(ab["frame_id"], fid, "right")
            if hi > lo:
                iou = _iou(run.obs["xyxy"][i:i + 1], ab["xyxy"][lo:hi])[0]
                lb = ab["labelled"][lo:hi]
                best_lab[n] = iou[lb].max() if lb.any() else 0.0
                best_unlab[n] = iou[~lb].max() if (~lb).any() else 0.0
                under[n] = ab["apple"][lo + int(np.argmax(iou))] if iou.max() >= min_iou else NONE
        unlabelled = (best_unlab >= min_iou) & (best_unlab > best_lab)
        edge = (best_lab > 0) & ~unlabelled
        votes = {"unlabelled_apple": int(unlabelled.sum()), "apple_edge": int(edge.sum()),
                 "background": int((~unlabelled & ~edge).sum())}
        cause = max(SPURIOUS_CAUSES, key=lambda c: (votes[c], -SPURIOUS_CAUSES.index(c)))
        apple = int(np.bincount(under[under != NONE]).argmax()) if (under != NONE).any() else NONE
        out.append({"landmark": int(run.landmark_id[k]), "observations": len(r), "cause": cause,
                    "detected_share": round(float(run.obs["detected"][r].mean()), 3), "apple_under": apple,
                    "apple_under_visible": bool(apple != NONE and run.truth.visible[apple]),
                    "apple_under_has_landmark": bool(apple != NONE and (run.lab.apple == apple).any())})
    return out


def _box_in(fid: np.ndarray, xyxy: np.ndarray, table_fid: np.ndarray, table_xyxy: np.ndarray,
            min_iou: float) -> np.ndarray:
    """Index ``(n,)`` into the table (rows ``table_fid``, ``table_xyxy``, any order) of the box of the same frame
    that overlaps each box ``xyxy (n, 4)`` most, where that IoU reaches ``min_iou``; else -1
    (:func:`stages.yieldmap.identity.best_boxes` on the table sorted by frame)."""
    from stages.yieldmap.identity import best_boxes

    if not len(table_fid):
        return np.full(len(fid), -1, np.int64)
    order = np.argsort(table_fid, kind="stable")
    best = best_boxes(table_fid[order], table_xyxy[order], np.asarray(fid), xyxy, min_iou)
    return np.where(best >= 0, order[np.maximum(best, 0)], -1)


def missed_causes(run: Run) -> list[dict]:
    """One record per visible apple without a landmark: the cause (see the module docstring), the frames its
    detections were in, and their scores."""
    if run.tracks is None:
        return []
    ab, tr, found = run.all_boxes, run.tracks, run.found
    apple_of_landmark = dict(zip(run.landmark_id.tolist(), run.lab.apple.tolist()))
    triangulated = set(tr["triangulated"].tolist())
    out = []
    for a in np.flatnonzero(run.truth.visible & ~found).tolist():
        m = ab["apple"] == a
        d = _box_in(ab["frame_id"][m], ab["xyxy"][m], run.det["frame_id"], run.det["xyxy"], 0.5)
        d = d[d >= 0]
        fid, dxy = run.det["frame_id"][d].astype(np.int64), run.det["xyxy"][d]
        # a track row or an observation that is this detection: the same box (IoU >= 0.9) in its frame
        t = _box_in(fid, dxy, tr["frame_id"], tr["xyxy"], 0.9)
        o = _box_in(fid, dxy, run.obs["frame_id"], run.obs["xyxy"], 0.9)
        fate = np.where(t < 0, 1, np.where(o >= 0, 2, np.where(np.isin(tr["track_id"][np.maximum(t, 0)],
                                                                    list(triangulated)), 4, 3)))
        votes = np.bincount(fate, minlength=5)
        if len(d) < MIN_VIEWS:
            cause = MISSED_CAUSES[0]
        else:
            cause = MISSED_CAUSES[int(np.argmax(votes[1:])) + 1]
        lm = [apple_of_landmark.get(int(run.obs["track_id"][i])) for i in o[o >= 0]]
        out.append({"apple": int(a), "cause": cause, "detected_frames": int(len(d)),
                    "scores": run.det["score"][d].astype(float).round(3).tolist(),
                    "landmarks_of": sorted({int(x) for x in lm if x is not None})})
    return out


def summary(run: Run) -> tuple[dict, list[dict], list[dict]]:
    """The yield summary's identity numbers and the causes' counts; the duplicate and spurious records."""
    ys = run.evaluation
    i, v, m = ys["identity"], ys["visible"], ys.get("matched", {})
    dups = duplicate_causes(run)
    spur = spurious_causes(run, i["box_iou"])
    missed = missed_causes(run)
    count = lambda recs, names: {c: sum(r["cause"] == c for r in recs) for c in names}
    untracked = [x for r in missed if r["cause"] == "never_tracked" for x in r["scores"]]
    q = lambda x: [round(float(p), 3) for p in np.percentile(x, [10, 50, 90])] if len(x) else None
    return {
        "landmarks": i["landmarks"], "recall": round(i["recall"], 4), "apples_found": i["apples_found"],
        "duplicates_share": round(i["duplicates_share"], 4), "same_pass": i["duplicates_same_pass"],
        "other_side": i["duplicates_other_side"], "spurious": i["spurious"],
        "spurious_share": round(i["spurious_share"], 4), "count_error_pct": round(v["count_error_pct"], 2),
        "mass_error_pct": round(v["mass_error_pct"], 2), "radius_mae_mm": m.get("radius_mae_mm") and round(
            m["radius_mae_mm"], 2), "position_error_median_m": round(i["position_error_median_m"], 4),
        "same_pass_causes": count(dups, DUP_CAUSES), "spurious_causes": count(spur, SPURIOUS_CAUSES),
        "spurious_on_an_apple_with_a_landmark": sum(r["apple_under_has_landmark"] for r in spur),
        "spurious_only_landmark_of_a_visible_apple": sum(r["apple_under_visible"] and not r["apple_under_has_landmark"]
                                                         for r in spur),
        "split_iou_p10_50_90": q([r["iou"] for r in dups if "iou" in r]),
        "break_gap_frames_p10_50_90": q([r["gap"] for r in dups if r["cause"].startswith("break")]),
        "spurious_observations_p10_50_90": q([r["observations"] for r in spur]),
        "missed": len(missed), "missed_causes": count(missed, MISSED_CAUSES),
        "never_tracked_scores_p10_50_90": q(untracked),
    }, dups, spur


RULES = {"iou > 0.15": lambda f: f["iou"] > 0.15, "iou > 0.25": lambda f: f["iou"] > 0.25,
         "iomin > 0.4": lambda f: f["iomin"] > 0.4, "centre distance < 0.5 size": lambda f: f["dist"] < 0.5,
         "centre distance < 0.6 size": lambda f: f["dist"] < 0.6,
         "lower score < 0.65 and iou > 0.15": lambda f: (f["min_score"] < 0.65) & (f["iou"] > 0.15)}
"""candidate rules for "two detections in one frame are one apple", scored by :func:`separability`"""


def separability(run: Run, scores: np.ndarray) -> dict:
    """Can one frame's two boxes on one apple be told from boxes on two neighbouring apples?

    Every pair of detections of a frame whose centres lie within 1.5 box sizes (sqrt(w h), the larger) is
    labelled by the truth boxes it overlaps most (IoU >= the identity IoU): one apple, or two labelled
    apples. Returns the counts of both kinds, the quantiles (10, 50, 90 %) of each pair feature per kind,
    and for every rule of :data:`RULES` how many pairs of each kind it would merge."""
    from stages.yieldmap.identity import observation_apples

    det = run.det
    order = np.argsort(det["frame_id"], kind="stable")
    fid, xyxy, sc = det["frame_id"][order], det["xyxy"][order], scores[order]
    apple = observation_apples(run.boxes, fid.astype(np.int64), xyxy, run.evaluation["identity"]["box_iou"])
    feats: dict[str, list] = {k: [] for k in ("same", "iou", "iomin", "dist", "min_score")}
    bounds = np.flatnonzero(np.r_[True, fid[1:] != fid[:-1], True])
    for lo, hi in itertools.pairwise(bounds):
        if hi - lo < 2:
            continue
        b, a = xyxy[lo:hi], apple[lo:hi]
        iou = _iou(b, b)
        area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        inter = iou * (area[:, None] + area[None, :]) / (1 + iou)
        size = np.sqrt(area)
        c = (b[:, :2] + b[:, 2:]) / 2
        dist = np.linalg.norm(c[:, None] - c[None, :], axis=-1) / np.maximum.outer(size, size)
        i, j = np.nonzero(np.triu((dist < 1.5) & (a[:, None] >= 0) & (a[None, :] >= 0), 1))
        feats["same"].append(a[i] == a[j])
        feats["iou"].append(iou[i, j])
        feats["iomin"].append(inter[i, j] / np.minimum(area[i], area[j]))
        feats["dist"].append(dist[i, j])
        feats["min_score"].append(np.minimum(sc[lo:hi][i], sc[lo:hi][j]))
    f = {k: np.concatenate(v) if v else np.zeros(0) for k, v in feats.items()}
    same = f["same"].astype(bool)
    q = lambda x: [round(float(p), 3) for p in np.percentile(x, [10, 50, 90])] if len(x) else None
    return {"pairs_one_apple": int(same.sum()), "pairs_two_apples": int((~same).sum()),
            "features_one_apple": {k: q(f[k][same]) for k in ("iou", "iomin", "dist", "min_score")},
            "features_two_apples": {k: q(f[k][~same]) for k in ("iou", "iomin", "dist", "min_score")},
            "rules_merge_one_apple_vs_two_apples": {name: [int((rule(f) & same).sum()), int((rule(f) & ~same).sum())]
                                                    for name, rule in RULES.items()}}


def overridden(cfg, update: dict):
    """The run config ``cfg`` with ``update`` ({section: {field: value or nested dict}}) merged in."""
    def merge(model, upd):
        data = model.model_dump()
        for k, v in upd.items():
            data[k] = merge(getattr(model, k), v) if isinstance(v, dict) else v
        return type(model)(**data)

    return cfg.model_copy(update={sec: merge(getattr(cfg, sec), upd) for sec, upd in update.items()})


def rerun(run: str, artifacts: Path, update: dict) -> tuple[Run, dict]:
    """Detect and track (only when ``update`` changes them; else the stored detections and tracks),
    triangulate, refine and yieldmap of the stored run in this process, its config with ``update``; the
    labelled result and the stages' wall times [s] (serial, one process)."""
    from pipeline.config import load_run_config
    from pipeline.runs import RunPaths
    from schemas.reports.georef import GeorefReport
    from schemas.sensors import FRAMES
    from schemas.table import TableRef
    from stages.detect import detect
    from stages.refine import refine
    from stages.track import track
    from stages.triangulate import triangulate
    from stages.yieldmap import yield_map

    art = artifacts / run
    cfg = overridden(load_run_config(RunPaths(ROOT, run)), update)
    read = lambda stage, name: pq.read_table(art / stage / f"{name}.parquet")
    frames = TableRef(str(art / "ingest" / "frames.parquet"), FRAMES)
    camera, poses = read("ingest", "camera"), read("georef", "frame_poses")
    geo = GeorefReport.model_validate(json.loads((art / "georef" / "georef.json").read_text()))
    truth = art / "simulate" / "work" / "truth"
    sec: dict[str, float] = {}
    t0 = time.perf_counter()
    dets = detect(frames, camera, config=cfg.detect)["detections"] if "detect" in update else read("detect",
                                                                                                   "detections")
    sec["detect"] = time.perf_counter() - t0
    retrack = "detect" in update or "track" in update
    tr = track(frames, dets, poses, camera, config=cfg.track)["tracks"] if retrack else read("track", "tracks")
    sec["track"] = time.perf_counter() - t0 - sec["detect"]
    tri = triangulate(tr, poses, camera, config=cfg.triangulate)
    ref = refine(poses, camera, tri["landmarks_init"], tri["observations_init"], truth, config=cfg.refine,
                 georef=geo, imu=read("ingest", "imu"), tracks=tr, **refine_lidar_inputs(art))
    # the tracks carry each box's detection score, which sizing's views use, as in a pipeline run
    ym = yield_map(ref["landmarks_refined"], ref["observations_refined"], ref["poses_refined"], camera, geo,
                   truth=truth, tracks=tr, config=cfg.yieldmap)
    sec["downstream"] = time.perf_counter() - t0 - sec["detect"] - sec["track"]
    ev = ym["yield_summary"]
    ev = (ev.model_dump() if hasattr(ev, "model_dump") else ev)["evaluation"]
    tables = {"landmarks_refined": ref["landmarks_refined"], "observations_refined": ref["observations_refined"],
              "poses_refined": ref["poses_refined"], "detections": dets}
    return label(art, tables, ev, tr, tri["landmarks_init"]), {k: round(v, 1) for k, v in sec.items()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="runs whose stored artifacts are diagnosed (data/artifacts/RUN)")
    ap.add_argument("--artifacts", type=Path, default=ROOT / "data" / "artifacts", help="folder of the runs")
    ap.add_argument("--variants", nargs="+", default=[],
                    help="also rerun detect/track -> yieldmap of each run in this process with each variant "
                         "NAME={\"section\": {\"field\": value}} (JSON merged into the run's config; 'stored' "
                         "rerun with the config as it is)")
    ap.add_argument("--separability", action="store_true",
                    help="also: can two boxes of one apple in a frame be told from boxes of two apples (stored runs)")
    ap.add_argument("--json", type=Path, help="write the summaries and every record here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    out = {}
    for name in args.runs:
        stored = load(name, args.artifacts)
        s, dups, spur = summary(stored)
        out[name] = {"summary": s, "same_pass": dups, "spurious": spur}
        print(name, "stored", json.dumps(s), flush=True)
        if args.separability:
            out[name]["separability"] = separability(stored, stored.det["score"])
            print(name, "separability", json.dumps(out[name]["separability"]), flush=True)
        for v in args.variants:
            label_, _, spec = v.partition("=")
            run, sec = rerun(name, args.artifacts, json.loads(spec) if spec else {})
            s, dups, spur = summary(run)
            out[f"{name}:{label_}"] = {"summary": s, "seconds": sec, "same_pass": dups, "spurious": spur}
            print(name, label_, json.dumps({**s, "seconds": sec}), flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
