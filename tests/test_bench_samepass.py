"""The causes ``bench.samepass`` gives second landmarks and spurious landmarks, on a hand-made labelled run.

Four true apples seen in frames 0-29 (boxes 10 px wide, one frame = one row of boxes):

- apple 0 is labelled in frames 0-16 at x 10-20. Landmark 1 sees it in frames 0-9 (detected), landmark 2
  in frames 3-5 with a second detection box beside landmark 1's (a split box), landmark 3 in frames 12-16;
  in frames 10-11 a detection lies on the apple that no landmark took (a break with the apple detected);
- apple 3 is labelled in frames 0-4 and 10-14 only; landmark 4 sees it in 0-4, landmark 5 in 10-14 (a break
  over frames where it is not labelled: hidden);
- apple 1 is visible in frames 0-4 at x 50-58 but never labelled (too little of it shows); landmark 6 sits
  on it (spurious by the labelling rule, on a real apple);
- apple 2 is labelled in frames 20-24 at x 100-110; landmark 7 sees it; landmark 8 is a box far from every
  apple (a background false positive), landmark 9 sees apple 2 from the other row side (not same-pass).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from bench.samepass import Run, duplicate_causes, missed_causes, spurious_causes
from stages.yieldmap.identity import NONE, Boxes, Labelled

MIN_IOU = 0.1


def _box(x: float, y: float = 10.0, w: float = 10.0) -> list[float]:
    return [x, y, x + w, y + w]


def _run() -> Run:
    # observations: (landmark, frame, box, apple label, detected)
    obs = [(1, f, _box(10), 0, True) for f in range(10)]
    obs += [(2, f, _box(14), 0, True) for f in range(3, 6)]
    obs += [(3, f, _box(10), 0, True) for f in range(12, 17)]
    obs += [(4, f, _box(200), 3, True) for f in range(5)]
    obs += [(5, f, _box(200), 3, True) for f in range(10, 15)]
    obs += [(6, f, _box(50, w=8), NONE, True) for f in range(5)]
    obs += [(7, f, _box(100), 2, True) for f in range(20, 25)]
    obs += [(8, f, _box(300, y=200), NONE, False) for f in range(20, 25)]
    obs += [(9, f, _box(100), 2, True) for f in range(25, 28)]
    tid, fid, xyxy, apple, det = (np.array(c) for c in zip(*obs, strict=True))
    # labelled truth boxes: apple 0 in 0-16, apple 3 in 0-4 and 10-14, apple 2 in 20-27
    lab_boxes = ([(f, 0, _box(10)) for f in range(17)] + [(f, 3, _box(200)) for f in [*range(5), *range(10, 15)]]
                 + [(f, 2, _box(100)) for f in range(20, 28)])
    lab_boxes.sort(key=lambda r: r[0])
    bf, ba, bx = (np.array(c) for c in zip(*lab_boxes, strict=True))
    every = [*lab_boxes, *[(f, 1, _box(50, w=8)) for f in range(5)]]
    every.sort(key=lambda r: r[0])
    ef, ea, ex = (np.array(c) for c in zip(*every, strict=True))
    labelled = np.array([a != 1 for _, a, _ in every])
    # detections: every detected observation, and the lone detection on apple 0 in frames 10-11
    dets = [(f, b) for f, b, d in zip(fid, xyxy, det, strict=True) if d] + [(10, _box(10)), (11, _box(10))]
    df, dx = (np.array(c) for c in zip(*dets, strict=True))
    ids = np.arange(1, 10)
    votes = np.bincount(tid[apple != NONE], minlength=10)[1:]
    lab = Labelled(apple=np.array([0, 0, 0, 3, 3, NONE, 2, NONE, 2]), share=np.ones(9), votes=votes,
                   side=np.array([1, 1, 1, 1, 1, 0, 1, 0, -1]))
    return Run(art=None, landmark_id=ids,
               obs={"track_id": tid, "frame_id": fid, "xyxy": xyxy.astype(float), "apple": apple, "detected": det},
               lab=lab, boxes=Boxes(bf, ba, bx.astype(float)),
               all_boxes={"frame_id": ef, "apple": ea, "xyxy": ex.astype(float), "labelled": labelled},
               det={"frame_id": df, "xyxy": dx.astype(float), "score": np.full(len(df), 0.9)},
               truth=SimpleNamespace(visible=np.array([True, True, True, True])), evaluation={})


def test_same_pass_duplicates_get_their_cause():
    causes = {r["dup"]: r["cause"] for r in duplicate_causes(_run())}
    # landmark 9 is apple 2 seen from the other side: not a same-pass duplicate
    assert causes == {2: "split_detections", 3: "break_detected", 5: "break_unseen"}


def test_spurious_landmarks_get_their_cause_and_the_apple_under_them():
    recs = {r["landmark"]: r for r in spurious_causes(_run(), MIN_IOU)}
    assert set(recs) == {6, 8}
    assert recs[6]["cause"] == "unlabelled_apple" and recs[6]["apple_under"] == 1
    assert recs[6]["apple_under_visible"] and not recs[6]["apple_under_has_landmark"]
    assert recs[8]["cause"] == "background" and recs[8]["apple_under"] == NONE and recs[8]["detected_share"] == 0.0


def _missed_run() -> Run:
    """Six visible apples, each at its own x (10 px boxes, frames 0-5), and what became of their detections:
    0 detected in 3 frames only; 1 detected in 6, in no track; 2 detected in 6, its track's observations in
    landmark 1, which is apple 3's; 3 has landmark 1 (found); 4 in track 60, which triangulate rejected;
    5 in track 70, triangulated, whose observations refine left out."""
    x = {a: 10.0 + 40 * a for a in range(6)}
    frames = {0: range(3), 1: range(6), 2: range(6), 3: range(6), 4: range(6), 5: range(6)}
    truth = sorted((f, a, _box(x[a])) for a, fr in frames.items() for f in fr)
    tf, ta, tx = (np.array(c) for c in zip(*truth, strict=True))
    dets = sorted((f, _box(x[a])) for a, fr in frames.items() for f in fr)
    df, dx = (np.array(c) for c in zip(*dets, strict=True))
    track_rows = ([(50, f, _box(x[2])) for f in range(6)] + [(51, f, _box(x[3])) for f in range(6)]
                  + [(60, f, _box(x[4])) for f in range(6)] + [(70, f, _box(x[5])) for f in range(6)])
    rid, rf, rx = (np.array(c) for c in zip(*track_rows, strict=True))
    # landmark 1 holds track 51's boxes on apple 3 (its majority) and track 50's on apple 2
    obs = [(1, f, _box(x[3])) for f in range(6)] + [(1, f, _box(x[2])) for f in range(4)]
    oid, of, ox = (np.array(c) for c in zip(*obs, strict=True))
    found = np.array([False, False, False, True, False, False])
    return Run(art=None, landmark_id=np.array([1]),
               obs={"track_id": oid, "frame_id": of, "xyxy": ox.astype(float), "apple": np.full(len(oid), NONE),
                    "detected": np.ones(len(oid), bool)},
               lab=Labelled(apple=np.array([3]), share=np.ones(1), votes=np.array([6]), side=np.ones(1, np.int64)),
               boxes=Boxes(tf, ta, tx.astype(float)),
               all_boxes={"frame_id": tf, "apple": ta, "xyxy": tx.astype(float), "labelled": np.ones(len(tf), bool)},
               det={"frame_id": df, "xyxy": dx.astype(float), "score": np.full(len(df), 0.5)},
               truth=SimpleNamespace(visible=np.ones(6, bool), apple_id=np.arange(6)), evaluation={},
               tracks={"track_id": rid, "frame_id": rf, "xyxy": rx.astype(float),
                       "triangulated": np.array([50, 51, 70])},
               found=found)


def test_missed_apples_get_the_fate_of_their_detections():
    recs = {r["apple"]: r for r in missed_causes(_missed_run())}
    assert {a: r["cause"] for a, r in recs.items()} == {
        0: "detected_under_min_views", 1: "never_tracked", 2: "in_another_landmark", 4: "not_triangulated",
        5: "dropped_by_refine"}
    assert recs[0]["detected_frames"] == 3 and recs[2]["landmarks_of"] == [3]
    assert recs[1]["scores"] == [0.5] * 6
