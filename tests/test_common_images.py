"""Decoding frames smaller or in grey (``decode_frame(..., reduction, grey)``), and the detector and tracker on them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from schemas.errors import ConfigError
from schemas.types import Intrinsics
from stages.common.boxes import iou_matrix
from stages.common.images import JPEG_REDUCTIONS, decode_frame
from stages.detect.color import ColorDetector
from stages.detect.config import ColorConfig, DetectConfig
from stages.track.config import TrackConfig, pixel_scale
from stages.track.points import PointTracker
from tests.worlds.detect import canopy, truth

W, H = 333, 201
"""a frame size no reduction divides, so the rounding of the reduced size shows"""


def square_frame() -> np.ndarray:
    """A dark BGR frame with a bright square over columns [96, 192) and rows [64, 128)."""
    img = np.full((H, W, 3), 40, np.uint8)
    img[64:128, 96:192] = 220
    return img


@pytest.mark.parametrize("reduction", JPEG_REDUCTIONS)
@pytest.mark.parametrize("grey", [False, True])
def test_a_jpeg_decodes_smaller_with_the_frame_geometry(reduction, grey):
    data = cv2.imencode(".jpg", square_frame(), [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    img = decode_frame("jpeg", W, H, data, None, reduction=reduction, grey=grey)
    assert img.shape[:2] == (-(-H // reduction), -(-W // reduction))
    assert img.ndim == (2 if grey else 3)
    # reduced pixel i covers frame pixels [r i, r i + r): the square's edges (multiples of 8) land on
    # whole reduced pixels, so its rows/columns are bright and the ones beside it dark (JPEG ringing at
    # quality 95 stays far below the half-way level 130 between the two grey levels)
    lum = img if grey else img.mean(axis=2)
    r = reduction
    inside = lum[64 // r:128 // r, 96 // r:192 // r]
    assert inside.min() > 130
    assert lum[64 // r - 1, 96 // r:192 // r].max() < 130 and lum[128 // r, 96 // r:192 // r].max() < 130
    assert lum[64 // r:128 // r, 96 // r - 1].max() < 130 and lum[64 // r:128 // r, 192 // r].max() < 130


def test_other_encodings_come_back_at_full_size_and_grey_is_their_bgr_converted():
    frame = square_frame()
    png = cv2.imencode(".png", frame)[1].tobytes()
    assert decode_frame("png", W, H, png, None, reduction=4).shape == (H, W, 3)
    rgb = np.ascontiguousarray(frame[..., ::-1]).tobytes()
    grey = decode_frame("raw:rgb8:%d" % (3 * W), W, H, rgb, None, reduction=2, grey=True)
    np.testing.assert_array_equal(grey, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))


def test_a_reduction_libjpeg_cannot_do_is_refused():
    with pytest.raises(ConfigError, match="reduction 3"):
        decode_frame("jpeg", W, H, b"\xff\xd8", None, reduction=3)


@pytest.mark.parametrize("diameter", [40.0, 28.0])
def test_the_colour_detector_finds_the_same_apples_in_a_reduced_decode(diameter):
    r = diameter / 2
    apples = [(80, 150, r), (260, 60, r), (150, 250, r * 0.9), (340, 230, r * 1.1)]
    img = canopy(320, 440, apples, seed=3, branch=False)
    data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    det = ColorDetector(DetectConfig(backend="color", color=ColorConfig(apple_diameter_px=diameter)))
    # the working scale is 15 / D: 0.375 for 40 px apples, which a half-size decode keeps (a quarter-size one
    # would need 1.5 times upsampling, more than decode_upscale_max = 1.1); 0.54 for 28 px apples, which the
    # half-size decode misses by 1.07 only, so the detector works on it as it is, at 0.5
    assert det.decode_reduction == 2
    full = det.detect(decode_frame("jpeg", 440, 320, data, None))
    small = det.detect(decode_frame("jpeg", 440, 320, data, None, reduction=2), (440, 320))
    assert len(small) == len(full) == len(apples)
    # boxes agree to within a working pixel q per edge (q = 1 / 0.375 = 2.7 and 1 / 0.5 = 2 frame px): an IoU
    # above (D - 2 q)^2 / D^2, 0.75 for 40 px and 0.73 for 28 px boxes
    q = 1 / min(det.scale, 0.5)
    assert (iou_matrix(small.boxes, full.boxes).max(axis=1) >= (diameter - 2 * q) ** 2 / diameter ** 2).all()
    assert (iou_matrix(small.boxes, truth(apples)).max(axis=0) >= 0.5).all()


@pytest.mark.parametrize(("width", "reduction"), [(512, 1), (1280, 2), (1920, 2), (2560, 4)])
def test_the_point_tracker_asks_for_the_smallest_grey_decode_that_keeps_its_tracking_width(width, reduction):
    cfg = TrackConfig()
    K = Intrinsics(fx=width / 2, fy=width / 2, cx=width / 2, cy=width / 3, width=width, height=2 * width // 3)
    tracker = PointTracker(cfg.points, cfg.motion_prior, K, pixel_scale(cfg, width))
    assert tracker.image_request.grey
    assert tracker.image_request.reduction == reduction
    assert -(-width // reduction) >= min(width, cfg.points.tracking_width_px)
