"""Which views size an apple, and how a box becomes a radius (issue 12, item 3).

Spheres are rendered into a pixel grid (a ray through each pixel centre, a z-buffer over the spheres), so the
boxes carry the quantisation, the off-axis stretch, the occlusion and the border cut that a detector's boxes
of a real fruit carry; the selection rule is checked on a hand-made set of observations; the detector's score
response is recovered from synthetic views with a known one. Nothing here reads a run's artifacts.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from schemas import landmarks as ls
from schemas import perception as ps
from stages.yieldmap.box_response import corrected, score_slope
from stages.yieldmap.evaluate import MapApples, Truth, _matched
from stages.yieldmap.identity import Labelled, radius_errors
from stages.yieldmap.size import apple_radius, silhouette_extent, view_radius
from stages.yieldmap.views import SizeViews, observation_scores, size_views, touching

F, W, H = 256.0, 512, 320
CX, CY = 255.5, 159.5


def render(centres: np.ndarray, radii: np.ndarray) -> list[tuple[float, float, float, float] | None]:
    """Visible-pixel box ``(x1, y1, x2, y2)`` [px] of each sphere (camera frame, optical axes) through a
    z-buffer over the ``W x H`` image; None for a sphere with no visible pixel. A box spans the outer edges of
    its extreme pixels (schemas.ground_truth's convention)."""
    col, row = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    d = np.stack([(col - CX) / F, (row - CY) / F, np.ones_like(col)], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    b = np.einsum("hwk,sk->shw", d, centres)
    disc = b * b - (np.sum(centres * centres, 1) - radii * radii)[:, None, None]
    t = np.where((disc >= 0) & (b > 0), b - np.sqrt(np.maximum(disc, 0)), np.inf)
    front = np.argmin(t, 0)
    hit = np.isfinite(np.min(t, 0))
    out = []
    for s in range(len(radii)):
        rr, cc = np.nonzero(hit & (front == s))
        out.append(None if not len(rr) else (cc.min() - 0.5, rr.min() - 0.5, cc.max() + 0.5, rr.max() + 0.5))
    return out


def _radius(box, centre) -> float:
    x1, y1, x2, y2 = box
    return float(view_radius(x2 - x1, y2 - y1, np.asarray(centre, float), F, F))


def _tolerance(r: float, centre) -> float:
    # each box edge lies within half a pixel of the silhouette's edge (the edge falls between the last pixel
    # centre inside and the first outside, the box edge half a pixel past the last inside), so each extent is
    # off by at most 1 px; at r / z <= 0.05 the radius is proportional to the extent to 0.3 % (the r^2 / z^2
    # terms of silhouette_extent), so the radius is off by at most r * 1 px / extent, 2 % slack for those terms
    x, y, z = centre
    extent = min(silhouette_extent(r, x, z, F), silhouette_extent(r, y, z, F))
    return 1.02 * r / extent


@pytest.mark.parametrize("centre", [(0.0, 0.0, 1.0), (0.55, 0.0, 1.0), (0.0, 0.4, 1.0), (0.7, -0.4, 1.1),
                                    (-0.62, 0.35, 0.9)])
def test_a_rendered_sphere_box_gives_its_radius_anywhere_in_view(centre):
    r = 0.04
    box = render(np.array([centre]), np.array([r]))[0]
    tol = _tolerance(r, centre)
    assert _radius(box, centre) == pytest.approx(r, abs=tol)
    x, _, z = centre
    stretch = np.hypot(x, z) / z
    if stretch > 1.2:  # the paper's on-axis formula reads an off-axis fruit as a bigger one, beyond the tolerance
        x1, y1, x2, y2 = box
        paper = float(view_radius(x2 - x1, y2 - y1, np.asarray(centre, float), F, F, model="paper"))
        assert paper - r > tol


def test_a_hidden_apple_box_is_smaller_and_touches_the_one_in_front():
    # the rear apple (r 40 mm at 1.2 m) is half hidden by a front one (r 35 mm at 1.0 m) beside it
    centres = np.array([[0.0, 0.0, 1.2], [-0.03, 0.0, 1.0]])
    radii = np.array([0.04, 0.035])
    rear, front = render(centres, radii)
    tol = _tolerance(0.04, centres[0])
    # occlusion only ever removes pixels: the rear box is smaller than its whole silhouette, beyond quantisation
    assert _radius(rear, centres[0]) < 0.04 - tol
    # and the two visible-pixel boxes touch: the touching rule drops both views
    boxes = np.array([rear, front])
    obs = ls.OBSERVATIONS.table({
        "track_id": np.array([1, 2]), "frame_id": np.array([0, 0]),
        "u_px": (boxes[:, 0] + boxes[:, 2]) / 2, "v_px": (boxes[:, 1] + boxes[:, 3]) / 2,
        "w_px": boxes[:, 2] - boxes[:, 0], "h_px": boxes[:, 3] - boxes[:, 1], "inlier": np.ones(2, bool)})
    np.testing.assert_array_equal(touching(obs, 1.0), [True, True])


def test_a_box_the_image_border_cuts_is_smaller_and_not_a_size_view():
    centre = np.array([-1.0, 0.0, 1.0])  # 45 deg off-axis: half the sphere lies left of the image
    box = render(centre[None], np.array([0.04]))[0]
    assert box[0] == -0.5  # cut at the image's left edge
    assert _radius(box, centre) < 0.04 - _tolerance(0.04, centre)
    obs = ls.OBSERVATIONS.table({"track_id": [7], "frame_id": [0], "u_px": [(box[0] + box[2]) / 2],
                                 "v_px": [(box[1] + box[3]) / 2], "w_px": [box[2] - box[0]],
                                 "h_px": [box[3] - box[1]], "inlier": [True]})
    v = size_views(np.array([7]), centre[None], obs, _poses(1), top=5, inliers_only=True, min_depth_m=0.05,
                   image_size=(W, H), border_px=2.0)
    assert not v.valid.any()


def _poses(n: int) -> pa.Table:
    """``n`` frames whose camera sits at the ENU origin, optical axes along ENU (camera coordinates = ENU)."""
    z = np.zeros(n)
    return ls.POSES_REFINED.table({"frame_id": np.arange(n), "stamp_ns": np.arange(n) * 10 ** 8, "x_m": z,
                                   "y_m": z, "z_m": z, "qx": z, "qy": z, "qz": z, "qw": np.ones(n), "dt_m": z,
                                   "dr_deg": z})


def test_the_selection_rule_on_hand_made_views():
    # three landmarks 1.5 m in front of the camera; boxes 20 px, centres in pixels
    xyz = np.array([[0.0, 0.0, 1.5], [0.2, 0.0, 1.5], [-0.4, 0.1, 1.5]])
    rows = [  # track, frame, u, v, source, score
        (1, 0, 250.0, 160.0, "detected", 0.9),   # A: a clean detected view: kept
        (1, 1, 250.0, 160.0, "propagated", None),  # A: propagated: dropped
        (1, 2, 250.0, 160.0, "detected", 0.8),   # A: touches B in frame 2: dropped (A has a clean view)
        (1, 3, 11.5, 160.0, "detected", 0.95),   # A: 1.5 px from the left border (< 2): dropped
        (2, 2, 270.5, 160.0, "detected", 0.7),   # B: touches A (0.5 px apart); B's only other view also touches
        (2, 4, 300.0, 160.0, "detected", 0.6),   # B: overlaps C in frame 4
        (3, 4, 310.0, 165.0, "detected", 0.85),  # C: overlaps B: dropped, C has a clean view
        (3, 5, 150.0, 200.0, "detected", 0.75),  # C: clean: kept
    ]
    tid, fid, u, v, src, sc = (list(c) for c in zip(*rows))
    n = len(rows)
    obs = ls.OBSERVATIONS.table({"track_id": tid, "frame_id": fid, "u_px": u, "v_px": v,
                                 "w_px": np.full(n, 20.0), "h_px": np.full(n, 20.0), "inlier": np.ones(n, bool)})
    tracks = ps.TRACKS.table({"track_id": tid, "frame_id": fid, "u_px": u, "v_px": v,
                              "x1_px": np.array(u) - 10, "y1_px": np.array(v) - 10, "x2_px": np.array(u) + 10,
                              "y2_px": np.array(v) + 10, "visible": np.ones(n, bool), "source": src,
                              "score": pa.array(sc, pa.float32())})
    scores = observation_scores(obs, tracks)
    np.testing.assert_allclose(scores, [np.nan if s is None else s for s in sc], rtol=1e-6)
    np.testing.assert_array_equal(touching(obs, 1.0), [False, False, True, False, True, True, True, False])
    views = size_views(np.array([1, 2, 3]), xyz, obs, _poses(6), top=10, inliers_only=True, min_depth_m=0.05,
                       image_size=(W, H), border_px=2.0, score=scores, touch_gap_px=1.0)
    kept = [sorted(np.round(views.score[k][views.valid[k]], 3).tolist()) for k in range(3)]
    # A: its clean view; B: no clean view, so both touching ones; C: its clean view
    assert kept == [[0.9], [0.6, 0.7], [0.75]]


def test_the_score_response_is_measured_within_apples_and_undone():
    rng = np.random.default_rng(5)
    n, t, beta, c, sigma = 300, 15, 1.2, 1.15, 0.05
    r = rng.uniform(0.03, 0.05, n)
    z = rng.uniform(1.0, 2.5, (n, t))
    x = rng.uniform(-0.5, 0.5, (n, t)) * z
    y = rng.uniform(-0.3, 0.3, (n, t)) * z
    score = rng.uniform(0.55, 1.0, (n, t))
    gain = c * np.exp(beta * (score - 1.0)) * np.exp(sigma * rng.standard_normal((n, t)))
    w = silhouette_extent(r[:, None], x, z, F) * gain
    h = silhouette_extent(r[:, None], y, z, F) * gain
    cam = np.stack([x, y, z], -1)
    views = SizeViews(w, h, cam, np.broadcast_to(np.eye(3), (n, t, 3, 3)).copy(), np.ones((n, t), bool), score)
    est = score_slope(views, F, F)
    # least squares on apple-demeaned data: standard error sigma / sqrt(sum of squared demeaned scores)
    ds = score - score.mean(1, keepdims=True)
    se = sigma / np.sqrt(np.sum(ds * ds))
    assert est == pytest.approx(beta, abs=4 * se)
    fixed = corrected(views, est, c)
    # what is left per view is the N(0, sigma) log noise and the slope's error times (score - 1) <= 0.45;
    # the median of t views has sd ~1.25 sigma / sqrt(t): 4 of those plus the slope term bound every apple
    bound = 4 * 1.25 * sigma / np.sqrt(t) + 4 * se * 0.45
    np.testing.assert_array_less(np.abs(np.log(apple_radius(fixed, F, F) / r)), bound)
    # uncorrected, the box scale and the low-score views put most apples beyond that bound
    assert np.median(np.abs(np.log(apple_radius(views, F, F) / r))) > bound


def test_without_scores_the_slope_is_zero_and_only_the_scale_applies():
    cam = np.array([[[0.0, 0.0, 2.0]]])
    views = SizeViews(np.array([[12.0]]), np.array([[10.0]]), cam, np.eye(3)[None, None], np.ones((1, 1), bool))
    assert score_slope(views, F, F) == 0.0
    fixed = corrected(views, 1.5, 1.25)
    np.testing.assert_allclose([fixed.w_px[0, 0], fixed.h_px[0, 0]], [12.0 / 1.25, 10.0 / 1.25])


def _truth(xyz, radius_mm, max_visibility) -> Truth:
    k = len(radius_mm)
    return Truth(apple_id=np.arange(k), xyz=np.asarray(xyz, float), mass_kg=0.75e-6 * np.asarray(radius_mm) ** 3,
                 radius_mm=np.asarray(radius_mm, float), row=np.zeros(k, np.int64), visible=np.ones(k, bool),
                 max_visibility=np.asarray(max_visibility, float), row_id=np.array([1]), fruit_row=np.array([True]),
                 lines=[np.array([[0.0, -1.0], [0.0, 1.0]])])


def test_identity_pairs_a_cluster_landmark_with_its_own_apple_not_the_nearest():
    # two apples of a cluster 8 cm apart, 35 and 45 mm; each landmark sized exactly, but apple 0's landmark
    # sits 1 cm from apple 1 and apple 1's 5 cm beyond it: the nearest pairs swap them
    t = _truth([[0.0, 0, 1], [0.08, 0, 1]], [35.0, 45.0], [0.6, 0.95])
    xyz = np.array([[0.07, 0, 1], [0.13, 0, 1]])
    apples = MapApples(xyz, np.array([0.035, 0.045]), t.mass_kg.copy(), 0.0, 1.0, np.array([2, 12]),
                       np.array(["measured", "measured"]))
    nn = _matched(t, apples, 0.25)
    assert nn["pairs"] == 2 and nn["radius_mae_mm"] == pytest.approx(10.0)
    lab = Labelled(apple=np.array([0, 1]), share=np.ones(2), votes=np.array([10, 10]), side=np.ones(2, np.int64))
    e = radius_errors(lab, apples, t)
    assert e["pairs"] == 2 and e["radius_mae_mm"] == pytest.approx(0.0) and e["mass_mae_g"] == pytest.approx(0.0)
    assert [b["pairs"] for b in e["by_max_visibility"]] == [0, 1, 1]
    assert [b["pairs"] for b in e["by_size_views"]] == [1, 0, 0, 1]
    assert e["by_radius_source"] == [{"bin": "measured", "pairs": 2, "radius_mae_mm": 0.0, "radius_bias_mm": 0.0}]


def test_identity_radius_errors_use_each_apple_first_landmark_only():
    t = _truth([[0.0, 0, 1]], [40.0], [1.0])
    # a second landmark of the apple (fewer votes) measured 10 mm too big does not enter; a spurious one neither
    apples = MapApples(np.zeros((3, 3)), np.array([0.042, 0.050, 0.030]), np.zeros(3), 0.0, 1.0)
    lab = Labelled(apple=np.array([0, 0, -1]), share=np.ones(3), votes=np.array([9, 4, 5]),
                   side=np.ones(3, np.int64))
    e = radius_errors(lab, apples, t)
    assert e["pairs"] == 1 and e["radius_bias_mm"] == pytest.approx(2.0) and e["by_size_views"] == []
