"""Association in the ``points`` tracker: the matching cascade, the coasting segment, the depth-aware pose
consensus and the folding of two tracks on one apple, each on a scenario whose answer is derived."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.types import Intrinsics
from stages.common.poses import Poses
from stages.track.assign import (
    assign,
    cascade_assign,
    pairwise_distance,
    segment_distance,
)
from stages.track.base import FrameInput
from stages.track.config import (
    MotionPriorConfig,
    PointsConfig,
    TrackConfig,
    pixel_scale,
)
from stages.track.duplicates import DuplicateWatch, fold_merged, resolve
from stages.track.points import PointTracker
from stages.track.prior import _column_median, _weighted_line, frame_consensus
from stages.track.rays import RayTriangulator
from stages.track.rows import TrackRows

# the camera drives east along x at 1.5 m height looking north (optical z = +y), 4 cm a frame
R_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
K = Intrinsics(520.0, 520.0, 319.5, 239.5, 640, 480)
STEP_M = 0.04
HALF_PX = 12.0


def poses(n: int) -> list[Poses]:
    return [Poses.from_arrays([R_NORTH], [np.array([t * STEP_M, 0.0, 1.5])]) for t in range(n)]


def boxes_of(pose: Poses, apples: np.ndarray) -> np.ndarray:
    """True boxes ``(m, 4)`` of ``apples (m, 3)`` [m, ENU], ``HALF_PX`` around each projected centre."""
    uv, _ = pose.project(K, apples, 0)
    return np.hstack([uv - HALF_PX, uv + HALF_PX])


def run(config: PointsConfig, prior: MotionPriorConfig, n: int, dets) -> TrackRows:
    """A bare tracker without images (every track coasts between detections); ``dets(t)`` gives the boxes."""
    tr = PointTracker(config, prior, K, pixel_scale(TrackConfig(), K.width))
    for t, pose in enumerate(poses(n)):
        b = np.asarray(dets(t), np.float64).reshape(-1, 4)
        tr.step(FrameInput(t, b, np.full(len(b), 0.9), pose, None))
    return tr.rows()


def ids_per_apple(rows: TrackRows, apples: np.ndarray, n: int) -> list[set[int]]:
    """Per apple, the ids of the detected rows matched one-to-one to it within half a box of its true centre;
    frames where two apples are that close to each other are ambiguous and skipped."""
    out = [set() for _ in apples]
    for t, pose in enumerate(poses(n)):
        uv, _ = pose.project(K, apples, 0)
        gap = pairwise_distance(uv, uv) + np.eye(len(uv)) * 1e9
        if (gap < HALF_PX / 2).any():
            continue
        sel = np.flatnonzero((rows.frame_id == t) & rows.detected)
        pairs, _, _ = assign(pairwise_distance(rows.uv[sel], uv), HALF_PX / 2)
        for i, a in pairs:
            out[a].add(int(rows.track_id[sel[i]]))
    return out


# ---------------------------------------------------------------------------------------------- assignment
def test_the_cascade_keeps_a_fresh_track_on_its_own_apple():
    # track 0 was detected last frame and expects its apple 2.4 px from detection 0; track 1 has coasted
    # for three frames and expects its apple 0.2 px from detection 0 and 7.2 px from detection 1 (a new
    # neighbour). The minimum-cost matching pairs both (4.6 + 0.2 = 4.8 < 2.4 + 7.2 = 9.6) and so swaps
    # track 0 onto the neighbour; the cascade serves track 0 first, and track 1 only gets what is left.
    cost = np.array([[2.4, 4.6], [0.2, 7.2]])
    pairs, _, _ = assign(cost, 9.0)
    assert pairs.tolist() == [[0, 1], [1, 0]]
    pairs, un_r, un_c = cascade_assign(cost, 9.0, np.array([0, 3]))
    assert pairs.tolist() == [[0, 0], [1, 1]] and not len(un_r) and not len(un_c)
    # beyond the gate the coasting track stays unmatched and the detection is left for a birth
    pairs, un_r, un_c = cascade_assign(cost, 7.0, np.array([0, 3]))
    assert pairs.tolist() == [[0, 0]] and un_r.tolist() == [1] and un_c.tolist() == [1]


def test_cascade_levels_and_empty_inputs():
    cost = np.array([[1.0, 2.0, 3.0], [1.0, 9.0, 9.0], [0.5, 0.5, 0.5]])
    # level 0 (row 2) takes column 0 at 0.5 (ties: the first), level 1 (rows 0, 1) shares columns 1 and 2
    pairs, un_r, un_c = cascade_assign(cost, 5.0, np.array([1, 1, 0]))
    assert pairs.tolist() == [[0, 1], [2, 0]] and un_r.tolist() == [1] and un_c.tolist() == [2]
    pairs, un_r, un_c = cascade_assign(np.zeros((0, 2)), 1.0, np.zeros(0, int))
    assert pairs.shape == (0, 2) and not len(un_r) and un_c.tolist() == [0, 1]


def test_segment_distance_is_euclidean_across_the_spread_and_shrinks_along_it():
    r = 5.0
    c = np.array([[10.0, 20.0], [10.0, 20.0]])
    s = np.array([[0.0, 0.0], [r, 0.0]])
    pts = np.array([[10.0 + r, 20.0], [10.0, 20.0 + r], [10.0 + 2 * r, 20.0]])
    d, nearest = segment_distance(c, s, pts, r)
    assert np.allclose(d[0], pairwise_distance(c[:1], pts)[0])
    # along the spread |s| = L: d^2 = L^2 - L^4 / (r^2 + L^2) = L^2 r^2 / (r^2 + L^2); for L = r: r / sqrt(2)
    assert d[1, 0] == pytest.approx(r / np.sqrt(2))
    assert d[1, 1] == pytest.approx(r)  # across: unchanged
    # twice as far along: e.s = 2 r^2, d^2 = 4 r^2 - 4 r^4 / (2 r^2) = 2 r^2
    assert d[1, 2] == pytest.approx(np.sqrt(2) * r)
    # the most plausible position: the segment's point nearest each detection, clipped to its end
    assert np.allclose(nearest[1], [[10.0 + r, 20.0], [10.0, 20.0], [10.0 + r, 20.0]])
    assert np.allclose(nearest[0], c[0])


# ---------------------------------------------------------------------------------------------- consensus
def test_frame_consensus_separates_rotation_from_translation():
    rng = np.random.default_rng(3)
    z = np.linspace(1.2, 3.0, 14)
    shift, trans = np.array([1.5, -0.7]), np.array([4.0, 2.0])
    off = shift + trans / z[:, None] + rng.normal(0, 0.1, (len(z), 2))
    off[[2, 9]] += [20.0, -15.0]  # two flows dragged onto leaves
    s, t = frame_consensus(off, z, min_tracks=3)
    assert np.allclose(s, shift, atol=0.3) and np.allclose(t, trans, atol=0.6)
    # one depth for every track: the two terms cannot be told apart; the median shift corrects them all
    same = np.full(8, 2.0)
    off = shift + trans / 2.0 + rng.normal(0, 0.1, (8, 2))
    s, t = frame_consensus(off, same, min_tracks=3)
    assert np.allclose(t, 0) and np.allclose(s, np.median(off, axis=0))
    # too few tracks for two terms per axis
    s, t = frame_consensus(off[:5], z[:5], min_tracks=3)
    assert np.allclose(t, 0) and np.allclose(s, np.median(off[:5], axis=0))


def test_consensus_fit_steps_are_the_median_and_the_weighted_least_squares_line():
    rng = np.random.default_rng(5)
    for m in (1, 2, 7, 8):  # odd and even row counts: the middle element, or the mean of the two middle ones
        v = rng.normal(0, 3, (m, 2))
        assert np.array_equal(_column_median(v), np.median(v, axis=0))
    x = rng.uniform(-0.3, 0.3, 12)
    r = np.stack([1.0 + 4.0 * x, -2.0 + 0.5 * x], axis=1) + rng.normal(0, 0.2, (12, 2))
    w = rng.uniform(0, 1, (12, 2))
    w[[3, 7], 0] = 0.0
    ref = np.stack([np.linalg.lstsq(np.stack([np.ones(12), x], 1) * np.sqrt(w[:, k, None]), r[:, k] * np.sqrt(w[:, k]),
                                    rcond=None)[0] for k in range(2)], axis=1)
    # the same 2x2 system solved two ways: rounding of a well-conditioned system (|x| <= 0.3, 12 rows), ~1e-15
    assert np.allclose(_weighted_line(x, r, w), ref, rtol=0, atol=1e-9)
    # every weighted row at one x: the line's slope is undetermined, lstsq's minimum-norm answer is taken
    w_one = np.zeros((12, 2))
    w_one[[0, 5], :] = 1.0
    x_one = x.copy()
    x_one[5] = x_one[0]
    line = _weighted_line(x_one, r, w_one)
    assert np.all(np.isfinite(line))
    assert np.allclose(line[0] + line[1] * x_one[0], r[[0, 5]].mean(axis=0))


# ---------------------------------------------------------------------------------------------- folding
def test_duplicate_watch_waits_for_the_parallax_that_would_part_two_apples():
    # r = 5 px, f = 500 px, sep = 8 cm at depth 2 m: B >= r z (z + sep) / (f sep) = 5 * 2 * 2.08 / 40 = 0.52 m
    w = DuplicateWatch(5.0, 500.0, 0.08)
    ids = np.array([3, 7, 9])
    c = np.array([[100.0, 100.0], [103.0, 100.0], [300.0, 300.0]])
    vis = np.ones(3, bool)
    depth = np.full(3, 2.0)
    assert [w.update(ids, c, vis, depth, 0.1) for _ in range(5)] == [[]] * 5  # 0.5 m < 0.52 m
    assert w.update(ids, c, vis, depth, 0.1) == [(0, 1)]  # older (id 3) first
    # a pair that parts (or is not visible) starts again
    w2 = DuplicateWatch(5.0, 500.0, 0.08)
    for _ in range(5):
        w2.update(ids, c, vis, depth, 0.1)
    w2.update(ids, c, np.array([True, False, True]), depth, 0.1)
    assert w2.update(ids, c, vis, depth, 0.1) == []
    assert DuplicateWatch(5.0, 500.0, 0.0).update(ids, c, vis, depth, 10.0) == []


def test_fold_merged_relabels_and_keeps_the_better_row_per_frame():
    # track 1 (older) and track 2 (folded into 1): frame 0 only 1; frame 1 both, 1 invisible, 2 detected;
    # frame 2 both visible, 1 detected. Track 3 was folded into 2, so it ends in 1 too.
    rows = TrackRows(np.array([1, 1, 2, 1, 2, 3]), np.array([0, 1, 1, 2, 2, 3]),
                     np.arange(12, dtype=float).reshape(6, 2), np.zeros((6, 4)),
                     np.array([True, False, True, True, True, True]),
                     np.array([True, False, True, True, False, True]), np.full(6, 0.9))
    assert resolve({2: 1, 3: 2}) == {2: 1, 3: 1}
    out = fold_merged(rows, {2: 1, 3: 2})
    assert out.track_id.tolist() == [1, 1, 1, 1] and out.frame_id.tolist() == [0, 1, 2, 3]
    assert out.uv[:, 0].tolist() == [0.0, 4.0, 6.0, 10.0]  # frame 1: track 2's visible row; frame 2: track 1's


def test_folded_rays_triangulate_like_one_track():
    X = np.array([0.3, 1.6, 1.4])
    ps = poses(12)
    rays = [(p.centre[0], (X - p.centre[0]) / np.linalg.norm(X - p.centre[0])) for p in ps]
    one, two = RayTriangulator(), RayTriangulator()
    one.extend(1)
    two.extend(2)
    for k, (c, d) in enumerate(rays):
        one.observe(np.array([0]), c, d[None])
        two.observe(np.array([k % 2]), c, d[None])
    two.fold(np.array([0]), np.array([1]))
    X1, ok1 = one.points(1.2)
    X2, ok2 = two.points(1.2)
    assert ok1[0] and ok2[0] and np.allclose(X1[0], X, atol=1e-9) and np.allclose(X2[0], X, atol=1e-9)


def test_one_apple_boxed_twice_is_one_track_but_apples_crossing_along_a_ray_stay_two():
    n = 30
    # (a) the detector boxes each apple twice: 7 px apart at the first query frame (beyond the 5.7 px
    # duplicate radius, so two tracks start), 3 px apart afterwards (both tracks follow the apple). At
    # depth 1.4-1.5 m the fold needs B >= 5.67 * 1.5 * 1.58 / (520 * 0.08) = 0.32 m: 9 frames of 4 cm.
    apples = np.array([[0.2, 1.5, 1.5], [0.5, 1.4, 1.6], [0.8, 1.45, 1.35]])

    def doubled(t):
        b = boxes_of(poses(n)[t], apples)
        return np.vstack([b, b + [7.0 if t == 0 else 3.0, 0, 7.0 if t == 0 else 3.0, 0]])

    folded = run(PointsConfig(), MotionPriorConfig(), n, doubled)
    apart = run(PointsConfig(fold_separation_m=0.0), MotionPriorConfig(), n, doubled)
    assert len(np.unique(apart.track_id)) == 6 and len(np.unique(folded.track_id)) == 3
    # the older of each pair (the exact box, born first) survives and follows its apple throughout
    assert ids_per_apple(folded, apples, n) == [{0}, {1}, {2}]
    key = folded.track_id * 1000 + folded.frame_id
    assert len(np.unique(key)) == len(key)  # one row per track and frame
    # (b) two apples 0.2 m apart in depth on one viewing ray at frame 10: their images part by
    # f * step * (1/1.3 - 1/1.5) = 2.1 px a frame, so they stay within the radius for about 5 frames
    # (0.2 m of travel), short of the 0.32 m two touching apples would need: they keep two identities
    x0 = 10 * STEP_M
    ray = np.array([0.25, 1.0, 0.0]) / np.linalg.norm([0.25, 1.0, 0.0])
    pair = np.array([[x0, 0.0, 1.5] + 1.3 / ray[1] * ray, [x0, 0.0, 1.5] + 1.5 / ray[1] * ray])
    rows = run(PointsConfig(), MotionPriorConfig(), n, lambda t: boxes_of(poses(n)[t], pair))
    ids = ids_per_apple(rows, pair, n)
    assert [len(v) for v in ids] == [1, 1] and ids[0] != ids[1], ids


# ---------------------------------------------------------------------------------------------- coasting
def test_a_coasting_track_at_the_wrong_depth_is_found_again_along_the_image_motion():
    # One apple at depth 1.5 m, detected at frame 0 (a query frame), hidden for frames 1-5, seen again from
    # frame 6. One ray gives no depth, so the track coasts at the initial 1.75 m: its anchor falls behind by
    # f * step * (1/1.5 - 1/1.75) = 1.98 px a frame, 11.9 px at frame 6, beyond the 11.3 px match radius.
    # At 30 % depth error the segment spans the step at 2.275 m, 520 * 0.04 * (1/1.75 - 1/2.275) = 2.74 px
    # a frame (16.4 px): the offset along it counts sqrt(11.9^2 - 11.9^2 16.4^2 / (11.3^2 + 16.4^2)) = 6.8 px.
    n = 16
    apple = np.array([[0.3, 1.5, 1.5]])

    def dets(t):
        return boxes_of(poses(n)[t], apple) if t == 0 or t >= 6 else np.zeros((0, 4))

    with_segment = run(PointsConfig(), MotionPriorConfig(), n, dets)
    point_anchor = run(PointsConfig(), MotionPriorConfig(coast_depth_error=(0.0, 0.0)), n, dets)
    assert [len(v) for v in ids_per_apple(with_segment, apple, n)] == [1]
    # without the segment the detection at frame 6 is left unmatched; the next query frame (10) starts a
    # second track while the first one coasts away
    assert [len(v) for v in ids_per_apple(point_anchor, apple, n)] == [2]
