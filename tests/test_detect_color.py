"""The colour detector on small synthetic canopies with known apples (positions and sizes)."""

from __future__ import annotations

import numpy as np
import pytest

from stages.common.boxes import iou_matrix
from stages.detect.color import ColorDetector
from stages.detect.color_mask import fill_holes, fruit_mask, redness
from stages.detect.color_split import fruit_peaks
from stages.detect.config import ColorConfig, DetectConfig
from tests.worlds.detect import BARK, canopy, truth


def detector(diameter, **kw):
    return ColorDetector(DetectConfig(backend="color", color=ColorConfig(apple_diameter_px=diameter, **kw)))


def iou_bound(diameter, expected, cfg: ColorConfig):
    """Worst IoU of a found apple's box with its true square box of side D = ``diameter``.

    The frame is worked on at s = work_diameter_px / expected; the mask edge is placed to within one
    working pixel (q = 1 / s full pixels) on each side, so the box side is box_scale * (D +- 2 q) and
    its centre is off by up to q per axis.
    """
    q = expected / cfg.work_diameter_px
    worst = 1.0
    for side in (cfg.box_scale * (diameter - 2 * q), cfg.box_scale * (diameter + 2 * q)):
        inter = max(min(side, diameter) - q, 0) ** 2
        worst = min(worst, inter / (side ** 2 + diameter ** 2 - inter))
    return worst


@pytest.mark.parametrize("diameter", [24.0, 40.0, 80.0])
def test_isolated_apples_are_found_at_their_size(diameter):
    r = diameter / 2
    # clear of the branch (the line y = 45 + 0.3 (x - 42) of the 300 x 420 frame)
    apples = [(80, 150, r), (260, 40, r), (150, 220, r * 0.9), (330, 230, r * 1.1)]
    img = canopy(300, 420, apples, seed=1)
    det = detector(diameter)
    d = det.detect(img)
    iou = iou_matrix(d.boxes, truth(apples))
    bound = np.array([iou_bound(2 * a[2], diameter, det.config.color) for a in apples])
    assert len(d) == len(apples), f"{len(d)} detections {d.boxes.round().tolist()}"
    # within the worst-case bound, and a hit by the evaluation's IoU 0.5 criterion
    assert (iou.max(0) >= np.maximum(bound, 0.5)).all(), (iou.max(0), bound)
    assert (d.scores >= 0.55).all()
    centres = (d.boxes[:, :2] + d.boxes[:, 2:]) / 2
    want = np.array([(cx, cy) for cx, cy, _ in apples])
    err = np.linalg.norm(centres[:, None] - want[None], axis=2).min(0)
    # one working pixel per axis plus half a pixel of resampling
    assert (err <= np.hypot(1, 1) * diameter / det.config.color.work_diameter_px + 0.5).all(), err


def test_touching_apples_are_split():
    r = 20.0
    # a pair touching side by side and a triple in an L: merged blobs in the mask
    apples = [(100, 100, r), (100 + 2 * r, 100, r), (300, 80, r), (300, 80 + 2 * r, r), (300 + 2 * r, 80, r)]
    img = canopy(260, 440, apples, seed=2, branch=False)
    _, mask = fruit_mask(img, 0.30, 0.15, (-0.15, 0.05), -0.05)
    import cv2

    assert cv2.connectedComponents(mask)[0] - 1 == 2  # the mask holds two blobs ...
    d = detector(2 * r).detect(img)
    iou = iou_matrix(d.boxes, truth(apples))
    # ... and the detector finds five apples. A box of a touching fruit may reach 0.25 r + 1 into its
    # neighbour (the disc is 1.25 r + 1): side about 1.1 * 2.25 r against 2 r, IoU ~ 4 / 5.4 = 0.73 > 0.5
    assert len(d) == len(apples)
    assert (iou.max(0) >= 0.5).all(), iou.max(0)


def test_apple_hanging_from_a_branch():
    """A thin branch joined to the fruit by hysteresis stretches the box by at most the disc margin."""
    d_apple = 40.0
    r = d_apple / 2
    img = canopy(200, 200, [(100, 100, r)], seed=6, branch=False)
    img[100 - int(r) - 30:100 - int(r) + 2, 97:103] = BARK  # a 6 px stalk/branch from above, touching the top
    cfg = ColorConfig(apple_diameter_px=d_apple)
    d = ColorDetector(DetectConfig(backend="color", color=cfg)).detect(img)
    assert len(d) == 1
    # the box may reach up the branch to the disc edge, grow * r + 1 working pixels from the centre
    q = d_apple / cfg.work_diameter_px  # full pixels per working pixel
    up = cfg.disc_grow * r + q
    height, width = cfg.box_scale * (r + up + q), cfg.box_scale * (d_apple + 2 * q)
    bound = d_apple ** 2 / (height * width)  # the true box inside the found one
    assert bound > 0.5
    assert iou_matrix(d.boxes, truth([(100, 100, r)]))[0, 0] >= bound


def test_weak_red_regions_without_a_blush_seed_are_ignored():
    img = canopy(240, 320, [], seed=3, branch=True)
    rel, mask = fruit_mask(img, 0.30, 0.15, (-0.15, 0.05), -0.05)
    # the branch is above the low threshold ...
    assert ((rel >= 0.15) & (rel < 0.30)).sum() > 100
    # ... but holds no seed, so neither the mask nor the detector keeps it
    assert mask.sum() == 0
    assert len(detector(40.0).detect(img)) == 0


@pytest.mark.parametrize("gain,cast", [(0.45, (0, 0, 0)), (1.0, (25, 0, 0)), (1.0, (0, 20, 0)), (0.7, (0, 0, 25))])
def test_lighting_and_colour_cast_do_not_change_detections(gain, cast):
    """Darker frames keep their redness ratio; a cast moves foliage and fruit together (reference)."""
    apples = [(90, 80, 18.0), (230, 150, 18.0), (120, 200, 16.0)]
    base = canopy(260, 340, apples, seed=4)
    img = np.clip(base * gain + np.array(cast, float), 0, 255).astype(np.uint8)
    d = detector(36.0).detect(img)
    assert len(d) == len(apples)
    assert (iou_matrix(d.boxes, truth(apples)).max(0) >= 0.5).all()


def test_redness_and_reference():
    px = np.array([[[50, 130, 60], [50, 50, 180]]], np.uint8)
    np.testing.assert_allclose(redness(px)[0], [(60 - 130) / 191, (180 - 50) / 231], rtol=1e-6)


def test_fill_holes_and_peaks_of_a_ring():
    mask = np.zeros((60, 60), np.uint8)
    import cv2

    cv2.circle(mask, (30, 30), 15, 1, -1)
    cv2.circle(mask, (33, 27), 4, 0, -1)  # a highlight hole inside the fruit
    filled = fill_holes(mask)
    assert filled[27, 33] == 1 and filled[0, 0] == 0
    xs, ys, r = fruit_peaks(filled, 2.0, 1.0)
    # one fruit: one peak at the centre, inscribed radius 15 (+-1 for the 3x3 distance mask)
    assert len(r) == 1 and abs(xs[0] - 30) <= 1 and abs(ys[0] - 30) <= 1 and abs(r[0] - 15) <= 1


def test_empty_and_tiny_frames():
    det = detector(40.0)
    assert len(det.detect(np.zeros((8, 8, 3), np.uint8))) == 0
    assert len(det.detect(canopy(100, 100, [], seed=5, branch=False))) == 0
