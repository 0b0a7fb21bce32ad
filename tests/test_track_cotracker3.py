"""The optional CoTracker3 plug-in: its errors without checkpoint or package, and its glue with a stand-in model.

The real model is never run here (CC-BY-NC weights are never downloaded); a stand-in
predictor with CoTracker3's online interface returns known point tracks instead.
"""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
import torch
from tests.worlds.track import camera_table, detections_table, frame_poses_table, frames_ref, make_world

from schemas.errors import ConfigError
from stages.track import TrackConfig, track
from stages.track.base import FrameInput
from stages.track.config import CoTracker3Config, PointsConfig
from stages.track.cotracker3 import MODEL_HW, CoTracker3Tracker, check_available


def test_no_checkpoint_names_the_config_key(tmp_path):
    w = make_world(n_frames=3, n_apples=3, seed=1)
    with pytest.raises(ConfigError, match=r"track\.cotracker3\.checkpoint"):
        track(frames_ref(w, tmp_path / "f.parquet"), detections_table(w), frame_poses_table(w), camera_table(w),
              config=TrackConfig(tracker="cotracker3"))
    with pytest.raises(ConfigError, match=r"track\.cotracker3\.checkpoint: no file at .*nothing\.pth"):
        check_available(CoTracker3Config(checkpoint=str(tmp_path / "nothing.pth")))


def test_missing_cotracker_package_names_the_config_key(tmp_path, monkeypatch):
    ckpt = tmp_path / "scaled_online.pth"
    ckpt.write_bytes(b"weights")
    # make `import cotracker.predictor` fail even if the package happens to be installed
    monkeypatch.setitem(sys.modules, "cotracker", None)
    with pytest.raises(ConfigError, match=r"track\.cotracker3\.checkpoint is set .* cotracker package cannot be"):
        check_available(CoTracker3Config(checkpoint=str(ckpt)))


class StandIn:
    """CoTracker3's online predictor interface over a static scene: every query stays where it was queried.

    ``hidden`` maps a query index to frames where it reports the point invisible.
    """

    step = 4

    def __init__(self, hidden: dict[int, set[int]]):
        self.hidden = hidden
        self.queries = None
        self.seen = 0
        self.calls = []

    def __call__(self, video_chunk, is_first_step=False, queries=None):
        assert video_chunk.shape[-2:] == MODEL_HW and video_chunk.shape[2] == 3
        if is_first_step:
            self.queries = queries[0].clone()
            self.seen = 0
            return None, None
        self.calls.append(video_chunk.shape[1])
        self.seen = video_chunk.shape[1] if self.seen == 0 else self.seen + self.step
        T = self.seen
        tracks = self.queries[None, None, :, 1:].repeat(1, T, 1, 1)
        t = torch.arange(T)[:, None]
        vis = t >= self.queries[None, :, 0]
        for q, frames in self.hidden.items():
            for f in frames:
                if f < T:
                    vis[f, q] = False
        return tracks, vis[None]


def test_glue_queries_duplicates_visibility_and_boxes():
    w = make_world(n_frames=25, step_m=0.0, n_apples=6, n_leaves=0, seed=7)  # static camera
    det = detections_table(w)
    fid = det.column("frame_id").to_numpy()
    box = np.stack([det.column(c).to_numpy() for c in ("x1_px", "y1_px", "x2_px", "y2_px")], 1)
    sc = det.column("score").to_numpy()
    n0 = int((fid == 0).sum())
    model = StandIn(hidden={0: set(range(5, 25))})
    tr = CoTracker3Tracker(CoTracker3Config(), PointsConfig(), w.K, predictor=model)
    for f in range(w.n_frames):
        m = fid == f
        tr.step(FrameInput(f, box[m], sc[m], w.poses[f], w.images[f]))
    rows = tr.rows()
    # queries at frames 0, 10, 20; the later ones repeat visible points, so only the n0 of frame 0 remain
    # -- except query 0, invisible from frame 5 on and so re-queried at frame 10
    ids = np.unique(rows.track_id)
    assert len(ids) == n0 + 1
    q0 = rows.track_id == 0
    # query 0 ends once it has been invisible for more than max_lost_frames (10): frames 0..15 exist
    assert rows.frame_id[q0].max() == 5 + PointsConfig().max_lost_frames - 1
    assert not rows.visible[q0 & (rows.frame_id >= 5)].any()
    # visible points match their apple's detection: the box is the detection's, the score is kept
    vis = rows.visible
    assert rows.detected[vis].all()
    # the model saw frames at its own resolution; tracks came back in full-resolution pixels
    c = (box[fid == 0][:, :2] + box[fid == 0][:, 2:]) / 2
    first = rows.uv[(rows.frame_id == 0)]
    assert np.abs(np.sort(first[:, 0]) - np.sort(c[:, 0])).max() < 1e-3
    # the online protocol: windows of two steps, then the remainder
    assert model.calls[0] == 2 * model.step and sum(model.calls) > w.n_frames


def test_stage_uses_the_plugin_when_the_checkpoint_and_package_exist(tmp_path, monkeypatch):
    ckpt = tmp_path / "scaled_online.pth"
    ckpt.write_bytes(b"weights")
    pkg = types.ModuleType("cotracker")
    mod = types.ModuleType("cotracker.predictor")

    class CoTrackerOnlinePredictor(StandIn, torch.nn.Module):
        def __init__(self, checkpoint, window_len):
            torch.nn.Module.__init__(self)
            StandIn.__init__(self, hidden={})
            assert checkpoint == str(ckpt) and window_len == 16

    mod.CoTrackerOnlinePredictor = CoTrackerOnlinePredictor
    pkg.predictor = mod
    monkeypatch.setitem(sys.modules, "cotracker", pkg)
    monkeypatch.setitem(sys.modules, "cotracker.predictor", mod)
    w = make_world(n_frames=20, step_m=0.0, n_apples=5, n_leaves=0, seed=8)
    out = track(frames_ref(w, tmp_path / "f.parquet"), detections_table(w), frame_poses_table(w), camera_table(w),
                config=TrackConfig(tracker="cotracker3", cotracker3={"checkpoint": str(ckpt)}))
    rep = out["track_report"]
    assert rep["tracker"] == "cotracker3" and rep["images_used"] and rep["tracks"]["kept"] > 0
