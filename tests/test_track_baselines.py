"""The box baselines (hungarian, sort, bytetrack) and their Kalman filters on scripted box sequences."""

from __future__ import annotations

import numpy as np
import pytest

from stages.track.base import FrameInput
from stages.track.boxes import centres
from stages.track.bytetrack import ByteTracker
from stages.track.config import BoxTrackerConfig, ByteTrackConfig, SortConfig
from stages.track.hungarian import HungarianTracker
from stages.track.kalman import SortKalman, XyahKalman
from stages.track.sort import SortTracker

W = 30.0  # box side [px]


def box(x: float, y: float = 100.0, w: float = W) -> list[float]:
    return [x - w / 2, y - w / 2, x + w / 2, y + w / 2]


def run(tracker, frames: list[list[tuple[list[float], float]]]):
    """Feed ``frames`` (per frame a list of (box, score)) and return the rows."""
    for f, dets in enumerate(frames):
        b = np.array([d[0] for d in dets], float).reshape(-1, 4)
        s = np.array([d[1] for d in dets], float)
        tracker.step(FrameInput(f, b, s, None))
    return tracker.rows()


def ids_by_frame(rows) -> dict[int, list[int]]:
    out: dict[int, list[int]] = {}
    for f, t in zip(rows.frame_id.tolist(), rows.track_id.tolist()):
        out.setdefault(f, []).append(t)
    return out


def test_kalman_box_conversions_round_trip():
    b = np.array([[10.0, 20.0, 40.0, 80.0], [0.0, 0.0, 5.0, 5.0]])
    np.testing.assert_allclose(SortKalman.to_box(SortKalman.to_z(b)), b, atol=1e-9)
    x = np.concatenate([XyahKalman.to_z(b), np.zeros((2, 4))], axis=1)
    np.testing.assert_allclose(XyahKalman.to_box(x), b, atol=1e-9)


def test_constant_velocity_filters_follow_a_moving_box_without_lag():
    v = 4.0  # px per frame
    sk, xk = SortKalman(), XyahKalman()
    sk.add(np.array([box(100.0)]))
    x, P = xk.initiate(np.array([box(100.0)]))
    for f in range(1, 30):
        sk.predict()
        sk.update(np.array([0]), np.array([box(100.0 + v * f)]))
        x, P = xk.predict(x, P)
        x, P = xk.update(x, P, np.array([box(100.0 + v * f)]))
    # a constant-velocity model has no steady-state lag on a constant velocity: the one-step
    # predictions land on the next box and the velocity states converge to v
    np.testing.assert_allclose(centres(sk.predict())[0], [100.0 + v * 30, 100.0], atol=0.05)
    assert sk.x[0, 4] == pytest.approx(v, abs=0.01)
    x, P = xk.predict(x, P)
    np.testing.assert_allclose(x[0, :2], [100.0 + v * 30, 100.0], atol=0.05)


def test_hungarian_keeps_ids_while_boxes_overlap_and_breaks_them_when_not():
    # shift d per frame: IoU = (W - d) / (W + d): 0.5 for d = 10 (kept), 0.2 for d = 20 (below 0.3)
    slow = run(HungarianTracker(BoxTrackerConfig()), [[(box(100 + 10 * f), 0.9), (box(400 - 10 * f), 0.8)]
                                                      for f in range(6)])
    assert len(np.unique(slow.track_id)) == 2 and len(slow) == 12
    fast = run(HungarianTracker(BoxTrackerConfig()), [[(box(100 + 20 * f), 0.9)] for f in range(6)])
    assert len(np.unique(fast.track_id)) == 6
    gap = run(HungarianTracker(BoxTrackerConfig()), [[(box(100), 0.9)], [], [(box(100), 0.9)]])
    assert len(np.unique(gap.track_id)) == 2, "max_age 0: a missed frame ends the track"
    aged = run(HungarianTracker(BoxTrackerConfig(max_age_frames=1)), [[(box(100), 0.9)], [], [(box(100), 0.9)]])
    assert len(np.unique(aged.track_id)) == 1


def test_sort_reports_after_min_hits_and_survives_max_age_frames():
    frames = [[(box(100 + 3 * f), 0.9)] + ([(box(400, 300), 0.8)] if f >= 4 else []) for f in range(10)]
    rows = run(SortTracker(SortConfig()), frames)
    by = ids_by_frame(rows)
    first = rows.track_id[rows.frame_id == 0][0]
    assert all(first in by[f] for f in range(10)), "the first box is reported in every frame"
    late = set(rows.track_id.tolist()) - {first}
    assert len(late) == 1
    late_frames = rows.frame_id[rows.track_id == late.pop()]
    # born at frame 4 with no hits; reported once it has min_hits = 3 consecutive matches: frame 7
    assert late_frames.min() == 4 + SortConfig().min_hits
    one_gap = run(SortTracker(SortConfig()), [[(box(100 + 3 * f), 0.9)] if f != 5 else [] for f in range(10)])
    assert len(np.unique(one_gap.track_id)) == 1, "max_age 1: one missed frame keeps the id"
    two_gap = run(SortTracker(SortConfig()), [[(box(100 + 3 * f), 0.9)] if f not in (5, 6) else []
                                              for f in range(12)])
    # deleted after two misses; the new track born at frame 7 is reported from its third match, frame 10
    assert len(np.unique(two_gap.track_id)) == 2
    assert two_gap.frame_id[two_gap.track_id != two_gap.track_id[0]].min() == 7 + SortConfig().min_hits


def test_bytetrack_uses_low_score_boxes_and_its_buffer():
    cfg = ByteTrackConfig()
    # the score dips below track_threshold for three frames: the second association keeps the track
    dip = [[(box(100 + 2 * f), 0.3 if 4 <= f < 7 else 0.9)] for f in range(10)]
    rows = run(ByteTracker(cfg), dip)
    assert len(np.unique(rows.track_id)) == 1 and sorted(rows.frame_id.tolist()) == list(range(10))
    hung = run(HungarianTracker(BoxTrackerConfig()), [[d for d in f if d[1] >= cfg.track_threshold] for f in dip])
    assert len(np.unique(hung.track_id)) == 2, "without the low boxes the track breaks"
    # a detection below track_threshold + new_track_margin never starts a track
    weak = run(ByteTracker(cfg), [[(box(100), 0.9)]] + [[(box(100), 0.9), (box(300), 0.55)] for _ in range(5)])
    assert len(np.unique(weak.track_id)) == 1
    # a later track is confirmed on its second frame; a lost one is re-found within the buffer, not after
    born = run(ByteTracker(cfg), [[(box(100), 0.9)] + ([(box(300), 0.9)] if f >= 3 else []) for f in range(6)])
    late = set(born.track_id.tolist()) - {born.track_id[born.frame_id == 0][0]}
    assert born.frame_id[born.track_id == late.pop()].min() == 4
    short = [[(box(100), 0.9)] if not 2 <= f < 2 + 10 else [] for f in range(15)]
    assert len(np.unique(run(ByteTracker(cfg), short).track_id)) == 1
    gone = cfg.track_buffer_frames + 5
    long_ = [[(box(100), 0.9)] if not 2 <= f < 2 + gone else [] for f in range(gone + 5)]
    assert len(np.unique(run(ByteTracker(cfg), long_).track_id)) == 2
