"""The ``points`` tracker on rendered rows: identities, the query protocol, and the motion prior under occlusion."""

from __future__ import annotations

import numpy as np
import pytest
from tests.worlds.track import (camera_table, detections_table, frame_poses_table, frames_ref, identity_report,
                              make_world)

from stages.track import TrackConfig, track
from stages.track.base import FrameInput
from stages.track.config import MotionPriorConfig, PointsConfig
from stages.track.points import PointTracker


def run_tracker(world, det, **points):
    """Run a bare PointTracker over the world with the detections table; returns its raw rows."""
    tr = PointTracker(PointsConfig(**points), MotionPriorConfig(), world.K)
    fid = det.column("frame_id").to_numpy()
    box = np.stack([det.column(c).to_numpy() for c in ("x1_px", "y1_px", "x2_px", "y2_px")], 1)
    sc = det.column("score").to_numpy()
    for f in range(world.n_frames):
        m = fid == f
        tr.step(FrameInput(f, box[m], sc[m], world.poses[f], world.images[f]))
    return tr.rows()


@pytest.mark.parametrize("seed", [0, 1])
def test_every_apple_keeps_one_identity(tmp_path, seed):
    w = make_world(n_frames=60, yaw_amp_deg=2, seed=seed)
    det = detections_table(w, miss=0.1, jitter_px=0.5, false_per_frame=0.2, seed=seed)
    out = track(frames_ref(w, tmp_path / "f.parquet"), det, frame_poses_table(w), camera_table(w),
                config=TrackConfig())
    rep = identity_report(out["tracks"], w)
    long_ = {a: v for a, v in rep.items() if v["frames"] >= 15}
    assert len(long_) >= 10
    assert all(len(v["ids"]) == 1 for v in long_.values()), {a: v["ids"] for a, v in long_.items()}
    owner: dict[int, list[int]] = {}
    for a, v in rep.items():
        for tid, n in v["ids"].items():
            if n >= 3:
                owner.setdefault(tid, []).append(a)
    assert all(len(a) == 1 for a in owner.values()), "a track follows two apples"
    # coverage from the first query frame of each apple: misses (10 %) are bridged by the flow, but a miss at
    # that query frame delays the birth by one query interval, so the mean is not 1
    vis = np.array(w.visibility) >= 0.5
    cov = []
    for a, v in long_.items():
        fr = np.flatnonzero(vis[:, a])
        q = fr[fr % PointsConfig().query_interval_frames == 0]
        if len(q):
            cov.append(max(v["ids"].values()) / (fr >= q[0]).sum())
    assert np.mean(cov) >= 0.9


def test_tracks_start_only_at_query_frames_and_duplicates_are_suppressed():
    w = make_world(n_frames=35, seed=3)
    det = detections_table(w, miss=0.3, seed=4)
    rows = run_tracker(w, det, isolated_birth_px=0.0)
    first = {t: rows.frame_id[rows.track_id == t].min() for t in np.unique(rows.track_id)}
    assert all(f % 10 == 0 for f in first.values()), first
    # between queries only a detection far from every live track starts one: apples entering the view
    rows = run_tracker(w, det)
    radius = PointsConfig().isolated_birth_px * w.K.width / TrackConfig().reference_width_px
    first = {t: rows.frame_id[rows.track_id == t].min() for t in np.unique(rows.track_id)}
    late = {t: f for t, f in first.items() if f % 10}
    assert late, "the scenario must have apples that appear between query frames"
    for t, f in late.items():
        born = rows.uv[(rows.track_id == t) & (rows.frame_id == f)][0]
        others = rows.uv[(rows.frame_id == f) & (rows.track_id != t) & np.isin(rows.track_id, [
            k for k, g in first.items() if g < f])]
        assert (np.linalg.norm(others - born, axis=1) > radius - 2.0).all(), (t, f)
    # a second, shifted box of the same apple at a query frame: within 17 px it is a duplicate
    w1 = make_world(n_frames=12, n_apples=1, n_leaves=0, seed=5, apples=np.array([[0.2, 1.4, 1.5]]))
    for shift, tracks_expected in ((10.0, 1), (25.0, 2)):
        b = w1.boxes[0][0]
        tr = PointTracker(PointsConfig(), MotionPriorConfig(), w1.K)
        tr.step(FrameInput(0, np.array([b, b + [shift, 0, shift, 0]]), np.array([0.9, 0.8]), w1.poses[0],
                           w1.images[0]))
        assert len(tr.ids) == tracks_expected


def occluded_row(yaw_amp_deg: float):
    """Four apples at 1.4 m; two leaves at 1.0 m slide over the second and fourth while the camera wobbles."""
    apples = np.array([[0.3, 1.4, 1.5], [0.6, 1.4, 1.6], [0.9, 1.4, 1.4], [1.2, 1.4, 1.55]])
    # a leaf at depth 1.0 on the ray from camera x = 0.4 (resp. 0.8) to apple 2 (resp. 4)
    s = 1.0 / 1.4
    leaves = np.array([[0.6 * s + 0.4 * (1 - s), 1.0, 1.5 + 0.1 * s], [1.2 * s + 0.8 * (1 - s), 1.0, 1.5 + 0.05 * s]])
    return make_world(n_frames=50, step_m=0.03, yaw_amp_deg=yaw_amp_deg, apples=apples, leaves=leaves,
                      leaf_size_m=0.04, seed=4)


def test_pose_prior_carries_an_apple_through_a_leaf_that_breaks_the_other_modes(tmp_path):
    # The leaf is nearer than the apple, so it slides across the image 1.4 times faster and hides the apple for
    # several frames. Only the poses prior knows where the apple is under the wobbling camera: its track
    # coasts there and the next detection continues it. Constant image velocity misses under the wobble,
    # and no prediction leaves the lost track where it was.
    w = occluded_row(yaw_amp_deg=3.0)
    hidden = np.flatnonzero(np.array(w.visibility)[:, 1] < 0.5)
    assert len(hidden) >= 3, "the scenario must hide apple 1 for a few frames"
    det = detections_table(w)
    ref = frames_ref(w, tmp_path / "f.parquet")
    ids = {}
    out = None
    for mode in ("poses", "velocity", "none"):
        res = track(ref, det, frame_poses_table(w), camera_table(w), config=TrackConfig(motion_prior={"mode": mode}))
        ids[mode] = identity_report(res["tracks"], w)[1]["ids"]
        out = res if mode == "poses" else out
    assert len(ids["poses"]) == 1, ids
    assert len(ids["velocity"]) >= 2 and len(ids["none"]) >= 2, ids
    # while hidden, the flow loses the apple (forward-backward check) or strays onto the leaf, never beyond
    # the gate; the track then coasts on its anchor, which the true poses keep on the hidden apple
    t = out["tracks"]
    tid = next(iter(ids["poses"]))
    sel = (t.column("track_id").to_numpy() == tid) & np.isin(t.column("frame_id").to_numpy(), hidden)
    f = t.column("frame_id").to_numpy()[sel]
    uv = np.stack([t.column("u_px").to_numpy()[sel], t.column("v_px").to_numpy()[sel]], 1)
    truth = np.array([(w.boxes[k][1][:2] + w.boxes[k][1][2:]) / 2 for k in f])
    err = np.linalg.norm(uv - truth, axis=1)
    coasting = ~t.column("visible").to_numpy(zero_copy_only=False)[sel]
    assert err.max() <= MotionPriorConfig().gate_px * w.K.width / TrackConfig().reference_width_px
    assert coasting.any() and err[coasting].max() < 0.5


def test_flow_alone_follows_apples_between_detections():
    # detections only every 5th frame: the rows in between are flow-propagated yet stay on the apples
    w = make_world(n_frames=30, n_leaves=0, seed=6)
    det = detections_table(w, skip_frames=tuple(f for f in range(30) if f % 5))
    rows = run_tracker(w, det)
    prop = rows.visible & ~rows.detected
    assert prop.sum() > 50
    err = []
    for i in np.flatnonzero(prop):
        f, c = rows.frame_id[i], rows.uv[i]
        truth = (w.boxes[f][:, :2] + w.boxes[f][:, 2:]) / 2
        err.append(np.min(np.linalg.norm(truth - c, axis=1)))
    # the flow of a ~30 px disc drifts by a pixel or two over four frames; far below the 17 px match radius
    assert np.median(err) < 2.0 and np.max(err) < PointsConfig().match_radius_px


def sliding_patch_sequence(n: int = 8, shift_px: float = 6.0):
    """A static camera over a textured wall with five textured discs; disc 0 slides right by ``shift_px``
    per frame (a leaf dragging the flow away), the others stay. Returns images and per-frame disc centres."""
    import cv2

    rng = np.random.default_rng(11)
    h, w = 240, 320
    wall = cv2.GaussianBlur(rng.normal(128, 40, (h, w)).astype(np.float32), (0, 0), 1.5)
    disc_tex = cv2.GaussianBlur(rng.normal(128, 60, (h, w)).astype(np.float32), (0, 0), 1.0)
    base = np.array([[80.0, 80.0], [200.0, 70.0], [250.0, 170.0], [90.0, 180.0], [160.0, 130.0]])
    images, centres_ = [], []
    yy, xx = np.mgrid[0:h, 0:w]
    for t in range(n):
        c = base.copy()
        c[0, 0] += shift_px * t
        img = wall.copy()
        for k, (cx, cy) in enumerate(c):
            m = (xx - cx) ** 2 + (yy - cy) ** 2 <= 12 ** 2
            # the texture moves with its disc, so the flow follows the disc
            img[m] = np.roll(disc_tex, (int(round(cy - base[k, 1])), int(round(cx - base[k, 0]))), (0, 1))[m]
        images.append(cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
        centres_.append(c)
    return images, centres_


def test_the_gate_stops_a_flow_that_leaves_the_anchor():
    from schemas.types import Intrinsics
    from stages.common.poses import Poses

    images, cs = sliding_patch_sequence()
    K = Intrinsics(300.0, 300.0, 159.5, 119.5, 320, 240)
    pose = Poses.from_arrays([np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])], [np.zeros(3)])
    half = np.array([12.0, 12.0])
    runs = {}
    for mode in ("poses", "none"):
        tr = PointTracker(PointsConfig(), MotionPriorConfig(mode=mode), K, px_scale=1.0)
        for t, (img, c) in enumerate(zip(images, cs)):
            # every disc detected at frame 0; afterwards only the static ones
            keep = slice(0, 5) if t == 0 else slice(1, 5)
            boxes = np.hstack([c[keep] - half, c[keep] + half])
            tr.step(FrameInput(t, boxes, np.full(len(boxes), 0.9), pose, img))
        r = tr.rows()
        first = r.track_id[(r.frame_id == 0) & (np.linalg.norm(r.uv - cs[0][0], axis=1) < 1)][0]
        runs[mode] = (r.take(r.track_id == first), tr.stats["flow_rejected_by_prior"])
    # the static discs give a zero consensus; the sliding one drifts 6 px a frame from its anchor: past the
    # 34 px gate (px_scale 1) at frame 6 of 8, the flow is rejected and the track stays where its apple was
    rows, rejected = runs["poses"]
    assert rejected >= 1
    assert not rows.visible[-1] and np.linalg.norm(rows.uv[-1] - cs[0][0]) < 1.0
    # with no prior nothing gates the flow: the track goes along with the sliding patch
    rows, rejected = runs["none"]
    assert rejected == 0 and rows.visible[-1]
    assert np.linalg.norm(rows.uv[-1] - cs[-1][0]) < 2.0
