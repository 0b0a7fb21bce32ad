"""The track stage end to end on rendered rows: schema, windows and stitching, and bad or empty input."""

from __future__ import annotations

import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from tests.worlds.track import (camera_table, detections_table, frame_poses_table, frames_ref, identity_report,
                              make_world)

from schemas import georef as gs
from schemas import perception as ps
from schemas import sensors as ss
from schemas.errors import InputDataError
from schemas.table import TableRef
from stages.track import TrackConfig, track
from stages.track.windows import plan_windows


@pytest.fixture(scope="module")
def row(tmp_path_factory):
    """A 70-frame row with imperfect detections, its frames written as JPEG rows (16 per row group)."""
    w = make_world(n_frames=70, yaw_amp_deg=2, seed=2)
    det = detections_table(w, miss=0.1, jitter_px=0.5, false_per_frame=0.2)
    return w, det, frames_ref(w, tmp_path_factory.mktemp("row") / "frames.parquet")


def run(w, det, ref, pmap=None, **cfg):
    kw = {} if pmap is None else {"pmap": pmap}
    return track(ref, det, frame_poses_table(w), camera_table(w), config=TrackConfig(**cfg), **kw)


def ids_per_apple(tracks, w) -> dict[int, int]:
    return {a: len(v["ids"]) for a, v in identity_report(tracks, w).items() if v["frames"] >= 15}


def test_output_follows_the_schema_ids_from_one_and_minimum_length(row):
    w, det, ref = row
    out = run(w, det, ref)
    t = ps.TRACKS.validate(out["tracks"])
    ids = t.column("track_id").to_numpy()
    assert ids.min() == 1 and set(ids) == set(range(1, ids.max() + 1))
    vis = t.column("visible").to_numpy(zero_copy_only=False)
    per_track = np.bincount(ids, weights=vis)[1:]
    assert per_track.min() >= TrackConfig().min_track_length
    src = set(t.column("source").to_pylist())
    assert src <= {"detected", "propagated"}
    det_rows = np.array(t.column("source").to_pylist()) == "detected"
    assert t.column("score").null_count == int((~det_rows).sum())
    rep = out["track_report"]
    assert rep["tracks"]["kept"] == ids.max() and rep["rows"]["total"] == t.num_rows
    assert rep["frames"] == rep["frames_decoded"] == w.n_frames and rep["undecodable_frames"]["count"] == 0


def test_windows_stitch_to_the_same_identities_as_one_window(row):
    w, det, ref = row
    whole = run(w, det, ref, windows={"frames": 0})
    # windows of at most 20 frames: 70 frames in four windows of 17-18, each with a 30-frame overlap
    parts = run(w, det, ref, windows={"frames": 20, "overlap_frames": 30})
    assert parts["track_report"]["windows"]["count"] == 4
    assert parts["track_report"]["windows"]["joined"] > 0
    assert ids_per_apple(parts["tracks"], w) == ids_per_apple(whole["tracks"], w)
    assert parts["track_report"]["tracks"]["kept"] == whole["track_report"]["tracks"]["kept"]


def test_parallel_partitions_give_the_serial_result(row):
    w, det, ref = row
    serial = run(w, det, ref, windows={"frames": 20, "overlap_frames": 30})
    with ThreadPoolExecutor(2) as ex:
        threaded = run(w, det, ref, pmap=lambda fn, items: list(ex.map(fn, items)),
                       windows={"frames": 20, "overlap_frames": 30})
    assert threaded["tracks"].equals(serial["tracks"])


def test_window_plan_covers_every_frame_once():
    ids = np.arange(0, 103)
    # 103 frames in windows of at most 25: five windows; the later four also track the 10 frames before their
    # own, so the boundaries move past the equal split (20.6 frames) until every window tracks 28.6, rounded
    ws = plan_windows(ids, 25, 10)
    assert [(x.begin, x.start, x.stop) for x in ws] == [(0, 0, 29), (19, 29, 47), (37, 47, 66), (56, 66, 84),
                                                        (74, 84, 103)]
    assert [x.stop - x.begin for x in ws] == [29, 28, 29, 28, 29]
    # an overlap as long as the windows: the equal split
    assert [(x.start, x.stop) for x in plan_windows(ids, 25, 30)] == [(0, 21), (21, 41), (41, 62), (62, 82), (82, 103)]
    assert plan_windows(ids, 0, 10) == [plan_windows(ids, 0, 10)[0]] and plan_windows(ids, 0, 10)[0].stop == 103
    assert plan_windows(np.array([], int), 25, 10) == []
    # frame ids need not start at 0 or be contiguous: bounds are ids, coverage is by position
    sparse = np.array([5, 6, 9, 12, 13, 20])
    assert [(x.begin, x.start, x.stop) for x in plan_windows(sparse, 3, 1)] == [(5, 5, 13), (12, 13, 21)]


@pytest.mark.parametrize("tracker", ["points", "hungarian", "sort", "bytetrack"])
def test_every_tracker_runs_through_the_stage(row, tracker):
    w, det, ref = row
    out = run(w, det, ref, tracker=tracker)
    ps.TRACKS.validate(out["tracks"])
    assert out["track_report"]["tracks"]["kept"] > 0
    assert out["track_report"]["images_used"] == (tracker == "points")


def test_undecodable_frames_are_counted_and_tracks_survive_them(tmp_path, row):
    w, det, _ = row
    bad = (20, 21, 45)
    ref = frames_ref(w, tmp_path / "bad.parquet", corrupt=bad)
    out = run(w, det, ref)
    rep = out["track_report"]
    assert rep["undecodable_frames"] == {"count": 3, "first_frame_ids": list(bad)}
    assert rep["frames_decoded"] == w.n_frames - 3
    # a frame without image is a gap the tracks coast over: identities are those of the clean run
    clean = run(w, det, row[2])
    assert ids_per_apple(out["tracks"], w) == ids_per_apple(clean["tracks"], w)
    # box trackers never decode, so they never see a bad frame
    box = run(w, det, ref, tracker="sort")["track_report"]
    assert box["undecodable_frames"]["count"] == 0 and box["images_used"] is False


def test_frames_without_detections_are_reported_and_flow_bridges_them(row):
    w, det, ref = row
    gap = list(range(30, 36))
    keep = ~np.isin(det.column("frame_id").to_numpy(), gap)
    out = run(w, det.filter(pa.array(keep)), ref)
    rep = out["track_report"]
    assert rep["frames_without_detections"] == {"count": len(gap), "first_frame_ids": gap}
    t = out["tracks"]
    in_gap = np.isin(t.column("frame_id").to_numpy(), gap)
    src = np.array(t.column("source").to_pylist())
    vis = t.column("visible").to_numpy(zero_copy_only=False)
    assert in_gap.any() and (src[in_gap] == "propagated").all() and vis[in_gap].any()
    # six frames without detections is fewer than max_undetected_frames: no apple changes identity
    clean = run(w, det, ref)
    assert ids_per_apple(t, w) == ids_per_apple(clean["tracks"], w)


def test_frames_without_pose_are_reported(row):
    w, det, ref = row
    out = track(ref, det, frame_poses_table(w, skip=(10, 11)), camera_table(w), config=TrackConfig())
    assert out["track_report"]["frames_without_pose"] == {"count": 2, "first_frame_ids": [10, 11]}
    assert out["track_report"]["tracks"]["kept"] > 0


def test_empty_runs(tmp_path, row):
    w, det, ref = row
    empty_frames = tmp_path / "empty.parquet"
    pq.write_table(ss.FRAMES.empty(), str(empty_frames))
    for tracker in ("points", "sort"):
        # an empty recording has no camera info either
        out = track(TableRef(str(empty_frames), ss.FRAMES), ps.DETECTIONS.empty(), gs.FRAME_POSES.empty(),
                    ss.CAMERA.empty(), config=TrackConfig(tracker=tracker))
        assert out["tracks"].num_rows == 0 and out["tracks"].schema.equals(ps.TRACKS.arrow())
        assert out["track_report"]["frames"] == 0 and out["track_report"]["tracks"]["kept"] == 0
    empty_keys = set(out["track_report"])
    out = run(w, ps.DETECTIONS.empty(), ref)
    assert out["tracks"].num_rows == 0
    assert set(out["track_report"]) == empty_keys, "an empty run reports the same fields"
    assert out["track_report"]["frames_without_detections"]["count"] == w.n_frames
    assert out["track_report"]["detections"] == 0


def test_bad_detections_are_errors_naming_the_field(row):
    w, det, ref = row
    other = det.set_column(0, "frame_id", pa.array(det.column("frame_id").to_numpy() + 1000))
    with pytest.raises(InputDataError, match="frame_id values absent from frames"):
        run(w, other, ref)
    x2 = det.column("x2_px").to_numpy().copy()
    x2[3] = np.nan
    nan = det.set_column(det.schema.get_field_index("x2_px"), "x2_px", pa.array(x2, pa.float32()))
    with pytest.raises(InputDataError, match=r"x2_px.* px of frame_id"):
        run(w, nan, ref)


def test_window_tasks_pickle(row):
    # a Dask worker receives WindowTask objects: they must survive pickling with their TableRef
    import stages.track.windows as tw
    w, det, ref = row
    captured = []
    run(w, det, ref, pmap=lambda fn, items: captured.extend(items) or [fn(x) for x in items],
        windows={"frames": 30, "overlap_frames": 10})
    back = pickle.loads(pickle.dumps(captured))
    assert [b.window for b in back] == [c.window for c in captured]
    assert tw.run_window(back[1]).rows.track_id.size == tw.run_window(captured[1]).rows.track_id.size
