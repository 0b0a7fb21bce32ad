"""Refine's split of a landmark whose track switched apples (stages.refine.switches): a track that jumped to the
touching neighbour becomes two landmarks, each on one apple; neighbours tracked apart are left alone."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from schemas.reports.refine import RefineReport
from stages.refine import RefineConfig, refine
from tests.worlds.switches import N_SWITCHED, switches_world
from tests.worlds.triangulate import camera_table

# the demo's landmark prior (data/runs/demo.yaml), as in the pairing tests
CFG = RefineConfig(landmark_prior_sigma_m=1.0)


def _config(enabled: bool) -> RefineConfig:
    a = CFG.association
    return CFG.model_copy(update={"association": a.model_copy(update={
        "switches": a.switches.model_copy(update={"enabled": enabled})})})


@pytest.fixture(scope="module")
def world():
    return switches_world()


def _refined(world, enabled: bool, tracks=None):
    return refine(world.frame_poses, camera_table(), world.tri["landmarks_init"], world.tri["observations_init"],
                  None, config=_config(enabled), tracks=world.tracks if tracks is None else tracks)


def _splits(out) -> dict[int, dict]:
    return {s["landmark"]: s for r in out["refine_report"]["association"]["rounds"] for s in r["splits"]}


def _purity(world, out) -> dict[int, float]:
    """Each refined landmark's share of its inlier observations on its most frequent true apple."""
    o = out["observations_refined"]
    ids = o.column("track_id").to_numpy()
    inl = o.column("inlier").to_numpy(zero_copy_only=False).astype(bool)
    kept = set(out["landmarks_refined"].column("track_id").to_pylist())
    share = {}
    for k in kept:
        a = world.obs_apple[(ids == k) & inl]
        share[k] = np.bincount(a).max() / len(a)
    return share


def _apples(world, out) -> list[int]:
    """The true apple of each refined landmark: the most frequent one among its inlier observations."""
    o = out["observations_refined"]
    ids = o.column("track_id").to_numpy()
    inl = o.column("inlier").to_numpy(zero_copy_only=False).astype(bool)
    return [int(np.bincount(world.obs_apple[(ids == k) & inl]).argmax())
            for k in out["landmarks_refined"].column("track_id").to_pylist()]


def test_a_switched_track_becomes_two_landmarks_each_on_one_apple(world):
    out = _refined(world, True)
    by_id = _splits(out)
    RefineReport.model_validate(out["refine_report"])  # the report's schema holds every split's record
    # the switched tracks are split where they switched. One may stay whole: its blend pulls the first
    # solve's poses, and its parts then miss their own points by more than max_part_median_px
    switched = [k for k in range(N_SWITCHED) if k in by_id]
    assert len(switched) >= N_SWITCHED - 1
    top = int(world.tri["observations_init"].column("track_id").to_numpy().max())
    for k in switched:
        assert abs(by_id[k]["cut_frame"] - world.switch_frame[k]) <= 1
        assert by_id[k]["new_landmark"] > top  # no id names two landmarks
    # one landmark per apple in the end: each split part found its apple (the neighbour's part joined the
    # neighbour's own track, a fragment), and a part split off an apple tracked apart joined it again
    apples = _apples(world, out)
    assert sorted(apples) == list(range(len(world.X)))
    share = _purity(world, out)
    assert sum(v < 0.9 for v in share.values()) <= N_SWITCHED - len(switched)


def test_without_the_split_the_switched_tracks_blend_two_apples(world):
    # the same world with the split off: the switched tracks stay landmarks on two apples, an
    # apple counts twice and another not at all (the test above fails without stages.refine.switches)
    out = _refined(world, False)
    share = _purity(world, out)
    assert sum(v < 0.9 for v in share.values()) >= N_SWITCHED - 1
    assert len(set(_apples(world, out))) < len(world.X)


def test_a_track_drifting_on_carried_boxes_is_not_split(world):
    # the boxes of one switched track after its switch are ones the tracker carried on without a detection:
    # that part is a track drifting, not a neighbour, and the landmark stays whole; without the tracker's
    # table nothing is split
    base = _splits(_refined(world, True))
    k = min(base)
    t = world.tracks
    tid, fid = t.column("track_id").to_numpy(), t.column("frame_id").to_numpy()
    carried = (tid == k) & (fid >= world.switch_frame[k])
    src = np.where(carried, "propagated", np.asarray(t.column("source").to_pylist(), dtype=object))
    tracks = t.set_column(t.schema.get_field_index("source"), "source",
                          pa.array(src.tolist(), t.schema.field("source").type))
    assert set(_splits(_refined(world, True, tracks))) == set(base) - {k}
    out = refine(world.frame_poses, camera_table(), world.tri["landmarks_init"], world.tri["observations_init"],
                 None, config=_config(True))
    assert not _splits(out)
