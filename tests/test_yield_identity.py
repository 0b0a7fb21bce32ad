"""Identity-based evaluation (stages.yieldmap.identity): each landmark is the apple its observations' boxes are.

A small yield world (tests.worlds.yieldmap.make_world) sees every apple from both corridors of its row in
one track, with exact boxes; its truth's boxes (MOT and visible-part boxes) are those boxes. The map is then
broken on purpose, once in each way the count can go wrong, and the table must name each error. One more
landmark sits on an apple that only ever shows a sliver (its boxes are in the visible-part table, outside the
annotation rule): it is that apple's, not spurious.
"""

from __future__ import annotations

import numpy as np
import pytest

from schemas import landmarks as ls
from schemas.ground_truth import BOXES, truth_path
from schemas.reports.base import report_json
from stages.yieldmap import YieldConfig, yield_map
from stages.yieldmap.identity import NONE, majority, row_side
from stages.yieldmap.size import reference_density
from tests.worlds.yieldmap import make_world, write_truth


def _write_mot(world, folder) -> None:
    """The world's observation boxes as MOT truth: frame_id + 1, apple_id + 1 (track 1000 + apple)."""
    o = world.observations.to_pydict()
    lines = [f"{f + 1},{t - 1000 + 1},{u - w / 2:.3f},{v - h / 2:.3f},{w:.3f},{h:.3f},1,1,1.0"
             for f, t, u, v, w, h in zip(o["frame_id"], o["track_id"], o["u_px"], o["v_px"], o["w_px"], o["h_px"])]
    path = truth_path(folder, "mot_gt")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


SLIVER_APPLE = 30
"""an apple of the world with no observation box (seed 44): given a few unlabelled boxes"""
SLIVER_FRAMES = list(range(10, 16))
SLIVER_BOX = (400.0, -300.0, 12.0, 12.0)
"""centre u, v, width, height [px] of its boxes (above the image, where no other box lies)"""


def _write_boxes(world, folder) -> None:
    """The truth's visible-part box table: every observation box, labelled; and the sliver apple's boxes,
    unlabelled."""
    o = world.observations.to_pydict()
    u, v, w, h = SLIVER_BOX
    n = len(SLIVER_FRAMES)
    fid = np.r_[o["frame_id"], SLIVER_FRAMES].astype(np.int64)
    aid = np.r_[np.asarray(o["track_id"]) - 1000, [SLIVER_APPLE] * n].astype(np.int64)
    cu, cv = np.r_[o["u_px"], [u] * n], np.r_[o["v_px"], [v] * n]
    cw, ch = np.r_[o["w_px"], [w] * n], np.r_[o["h_px"], [h] * n]
    f32 = lambda a: np.asarray(a, np.float32)
    box = {"x1_px": f32(cu - cw / 2), "y1_px": f32(cv - ch / 2), "x2_px": f32(cu + cw / 2), "y2_px": f32(cv + ch / 2)}
    cols = {"frame_id": fid, "apple_id": aid, **box, **{f"full_{k}": a for k, a in box.items()},
            "u_px": f32(cu), "v_px": f32(cv), "depth_m": f32(np.ones(len(fid))),
            "visible_px": np.full(len(fid), 100, np.int32), "total_px": np.full(len(fid), 100, np.int32),
            "visibility": f32(np.r_[np.ones(len(o["frame_id"])), [0.1] * n]),
            "labelled": np.r_[np.ones(len(o["frame_id"]), bool), np.zeros(n, bool)]}
    import pyarrow.parquet as pq

    pq.write_table(BOXES.table(cols), truth_path(folder, "boxes"))


def _sides(world, frame_id: np.ndarray, apple: int) -> np.ndarray:
    """Row side (+1 / -1) of the cameras of ``frame_id`` against apple ``apple``'s row line."""
    C = np.stack([world.poses_refined.column(c).to_numpy() for c in ("x_m", "y_m")], 1)[frame_id]
    r = world.info["all_row"][apple] - 1
    return row_side(C, [np.array([world.row_starts[r], world.row_ends[r]])], np.zeros(len(C), np.int64))


def _broken(tmp_path_factory, sliver: bool):
    """The world and its map with one apple missed, one split across the row sides, one split within a pass,
    one landmark on nothing and (``sliver``) one on the sliver apple; returns the world, the identity section,
    the boxes per true apple and the whole evaluation."""
    w = make_world(rows=2, trees_per_row=3, seed=44)
    folder = tmp_path_factory.mktemp("identity") / "truth"
    boxes_per_apple = np.bincount(w.observations.column("track_id").to_numpy() - 1000,
                                  minlength=len(w.info["all_xyz"]))
    write_truth(w, folder, reference_density(0.080, 0.200), visible_frames=boxes_per_apple)
    _write_mot(w, folder)
    _write_boxes(w, folder)

    lm, obs = w.landmarks_refined.to_pydict(), w.observations.to_pydict()
    tid = np.array(obs["track_id"])
    fid = np.array(obs["frame_id"])
    apples = np.array(lm["track_id"]) - 1000
    missed, across, within = (int(a) for a in apples[:3])
    new_tid = tid.copy()
    keep = tid != 1000 + missed
    # across: the observations from the side with fewer views become a second landmark
    mine = np.flatnonzero(tid == 1000 + across)
    side = _sides(w, fid[mine], across)
    major = 1 if (side == 1).sum() >= (side == -1).sum() else -1
    new_tid[mine[side != major]] = 900
    # within: seen from one side only (the other side's views dropped), the later half of its views become a
    # second landmark of the same pass
    mine = np.flatnonzero(tid == 1000 + within)
    side = _sides(w, fid[mine], within)
    keep[mine[side != side[0]]] = False
    one = mine[side == side[0]]
    new_tid[one[len(one) // 2 + 1:]] = 901
    obs = {k: list(np.asarray(v)[keep]) for k, v in obs.items()}
    obs["track_id"] = list(new_tid[keep])
    # spurious: a landmark whose boxes lie where no apple is labelled (above the image)
    n_sp = 6
    for k, v in (("track_id", 902), ("frame_id", 0), ("u_px", 50.0), ("v_px", -200.0), ("w_px", 10.0),
                 ("h_px", 10.0), ("inlier", True)):
        obs[k] += [v] * n_sp
    obs["frame_id"][-n_sp:] = list(range(n_sp))
    src = {900: across, 901: within, 902: within}
    shift = {900: 0.05, 901: 0.02, 902: 1.0}
    if sliver:  # a landmark on the sliver apple's unlabelled boxes
        u, v, bw, bh = SLIVER_BOX
        for k, val in (("track_id", 903), ("u_px", u), ("v_px", v), ("w_px", bw), ("h_px", bh), ("inlier", True)):
            obs[k] += [val] * len(SLIVER_FRAMES)
        obs["frame_id"] += SLIVER_FRAMES
        src[903], shift[903] = within, 2.0
    rows = {k: [v for v, t in zip(vals, lm["track_id"]) if t != 1000 + missed] for k, vals in lm.items()}
    for t, a in src.items():
        i = lm["track_id"].index(1000 + a)
        for k in lm:
            rows[k].append(lm[k][i])
        rows["track_id"][-1] = t
        rows["x_m"][-1] += shift[t]
    landmarks = ls.LANDMARKS_REFINED.table(rows)
    observations = ls.OBSERVATIONS.table(obs)
    y = yield_map(landmarks, observations, w.poses_refined, w.camera, w.georef, truth=folder, config=YieldConfig())
    evaluation = report_json(y["yield_summary"])["evaluation"]
    return w, evaluation["identity"], boxes_per_apple, evaluation


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    return _broken(tmp_path_factory, sliver=True)


@pytest.fixture(scope="module")
def broken_exact(tmp_path_factory):
    """As ``broken`` without the sliver apple's landmark (whose boxes are not its apple's size)."""
    return _broken(tmp_path_factory, sliver=False)


def test_each_error_is_named(broken):
    w, e, boxes_per_apple, _ = broken
    visible = int((boxes_per_apple >= 5).sum())
    assert e["visible_apples"] == visible == w.landmarks_refined.num_rows
    assert e["landmarks"] == visible - 1 + 4
    # one missed apple
    assert e["apples_found"] == visible - 1 and e["recall"] == pytest.approx((visible - 1) / visible)
    # one second landmark from the other side, one from the same pass, one landmark on nothing
    assert (e["duplicates"], e["duplicates_same_pass"], e["duplicates_other_side"], e["spurious"]) == (2, 1, 1, 1)
    # the landmark on the sliver apple is on an apple, one that is not visible by the annotation rule
    assert e["landmarks_on_apples"] == e["landmarks"] - 1 and e["landmarks_on_rarely_seen"] == 1
    assert e["duplicates_share"] == pytest.approx(2 / e["landmarks"])
    assert e["spurious_share"] == pytest.approx(1 / e["landmarks"])


def test_positions_are_per_apple_and_across_sides(broken):
    _, e, _, _ = broken
    # the world's landmarks sit on their apples; each apple's first landmark is the one with most views,
    # so the shifted second landmarks do not enter the position error (to a micrometre: the truth reaches
    # the run's ENU frame through WGS84)
    assert e["position_error_median_m"] == pytest.approx(0.0, abs=1e-6)
    assert e["position_error_p90_m"] == pytest.approx(0.0, abs=1e-6)
    # every landmark's views come from both corridors but have one majority side: the apple split across
    # the sides is the only one with landmarks of two sides, 5 cm apart
    assert e["cross_side_apples"] == 1
    assert e["cross_side_distance_median_m"] == pytest.approx(0.05, abs=1e-6)


def test_radius_errors_pair_each_found_apple_with_its_first_landmark(broken_exact):
    _, e, _, evaluation = broken_exact
    r = evaluation["radius_by_identity"]
    # one pair per apple found (visible or not); the world's boxes are exact, so each first landmark's radius is
    # its apple's to float32 rounding (2^-24 relative: under 1e-5 mm on 50 mm)
    assert r["pairs"] == e["apples_found"] + e["landmarks_on_rarely_seen"]
    assert r["radius_mae_mm"] == pytest.approx(0.0, abs=1e-4)
    assert sum(b["pairs"] for b in r["by_max_visibility"]) == r["pairs"]
    assert sum(b["pairs"] for b in r["by_size_views"]) == r["pairs"]


def test_majority_votes_per_segment():
    labels = np.array([3, 3, 5, NONE, NONE, NONE, 7, 2, 2, 7])
    seg = np.array([0, 0, 0, 1, 1, 2, 2, 3, 3, 3])
    win, share = majority(labels, seg, 5)
    # segment 2 ties NONE and 7: the smaller label (NONE) wins, so a half-unlabelled landmark is spurious
    np.testing.assert_array_equal(win, [3, NONE, NONE, 2, NONE])
    np.testing.assert_allclose(share[:4], [2 / 3, 1.0, 0.5, 2 / 3])
    assert np.isnan(share[4])
