"""Ingest's look at an encoded frame without decoding it: its size from the header (JPEG, PNG, BMP, WebP) and
whether a JPEG is whole (its marker structure)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stages.ingest.frame_checks import encoded_frame
from stages.ingest.imagesize import encoded_size
from stages.ingest.jpeg import jpeg_damage

W, H = 53, 37  # odd sizes: a swapped or rounded width/height shows


def _image() -> np.ndarray:
    rng = np.random.default_rng(3)
    return cv2.GaussianBlur((rng.random((H, W, 3)) * 255).astype(np.uint8), (5, 5), 0)


@pytest.mark.parametrize("ext, params, fmt", [
    (".jpg", [], "jpeg"), (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1], "jpeg"), (".png", [], "png"),
    (".bmp", [], "bmp"), (".webp", [cv2.IMWRITE_WEBP_QUALITY, 80], "webp"),
    (".webp", [cv2.IMWRITE_WEBP_QUALITY, 101], "webp"),  # quality above 100: lossless (VP8L)
], ids=["jpeg", "jpeg-progressive", "png", "bmp", "webp-lossy", "webp-lossless"])
def test_size_from_the_header_and_whole_images_pass(ext, params, fmt):
    data = cv2.imencode(ext, _image(), params)[1].tobytes()
    assert encoded_size(data) == (fmt, W, H)
    assert encoded_frame(data, "x") == (fmt, W, H, None)


def test_damaged_jpegs_are_named_like_libjpeg_names_them():
    data = cv2.imencode(".jpg", _image(), [cv2.IMWRITE_JPEG_RST_INTERVAL, 1])[1].tobytes()
    assert jpeg_damage(data) is None
    assert jpeg_damage(data[:-2]) == "Premature end of JPEG file (no end-of-image marker)"
    assert jpeg_damage(data[: len(data) // 2]) == "Premature end of JPEG file (no end-of-image marker)"
    # restart markers run D0, D1, ..., D7, D0: swap the second for another and the sequence breaks
    rst = [i for i in range(len(data) - 1) if data[i] == 0xFF and 0xD0 <= data[i + 1] <= 0xD7]
    assert len(rst) >= 2
    broken = bytearray(data)
    broken[rst[1] + 1] = 0xD5
    assert jpeg_damage(bytes(broken)) == "Corrupt JPEG data: found marker 0xd5 instead of RST1"
    # a start-of-frame marker cannot appear inside the compressed data
    sos = data.find(b"\xff\xda")
    inside = data[: sos + 40] + b"\xff\xc0" + data[sos + 42:]
    assert jpeg_damage(inside).startswith("Corrupt JPEG data: marker 0xc0 inside the compressed data")
    assert jpeg_damage(b"") == "Not a JPEG file (no start-of-image marker)"


def test_a_frame_ingest_cannot_read_is_flagged_with_what_is_wrong():
    jpeg = cv2.imencode(".jpg", _image())[1].tobytes()
    assert encoded_frame(b"", "jpeg") == ("jpeg", 0, 0, ("unreadable_image_header", "empty image data"))
    junk = b"\x00\x01garbage"
    fmt, w, h, problem = encoded_frame(junk, "tiff")
    assert (fmt, w, h) == ("tiff", 0, 0)
    assert problem == ("unreadable_image_header", f"unreadable image header (first bytes {junk[:8].hex()})")
    assert encoded_frame(jpeg[:-10], "jpeg")[3] == ("damaged_jpeg",
                                                   "Premature end of JPEG file (no end-of-image marker)")
