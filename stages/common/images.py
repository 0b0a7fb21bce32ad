"""Decoding the images of the ``frames`` artifact (JPEG/PNG bytes, raw sensor_msgs/Image, or a file path)."""

from __future__ import annotations

import logging

import numpy as np

from schemas.errors import ConfigError

log = logging.getLogger(__name__)

_RAW_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8UC1": 1, "8UC3": 3}
RAW_ENCODINGS = frozenset(_RAW_CHANNELS)
"""the sensor_msgs/Image encodings :func:`decode_frame` decodes"""
JPEG_REDUCTIONS = (1, 2, 4, 8)
"""the factors libjpeg decodes a JPEG smaller by straight from its DCT coefficients"""
_JPEG_MAGIC = b"\xff\xd8"


def coarsest_reduction(scale: float, upscale_max: float) -> int:
    """The largest of :data:`JPEG_REDUCTIONS` whose decode is at most ``upscale_max`` times smaller than the
    image a consumer works on, ``scale`` times the frame's size (``r * scale <= upscale_max``; 1 always)."""
    return max(r for r in JPEG_REDUCTIONS if r == 1 or r * scale <= upscale_max)


def decode_frame(encoding: str, width: int, height: int, image: bytes | None, path: str | None, *,
                 reduction: int = 1, grey: bool = False) -> np.ndarray | None:
    """The frame as a BGR ``uint8`` array ``(H, W, 3)`` (``(H, W)`` grey with ``grey``), or ``None`` when
    it cannot be decoded.

    ``reduction`` (one of :data:`JPEG_REDUCTIONS`): a JPEG is decoded that many times smaller straight
    from its DCT coefficients, ``ceil(W / r) x ceil(H / r)`` px (reduced pixel ``i`` covers frame pixels
    ``[r i, r i + r)``), for a fraction of a full decode's cost; other encodings come back at full size,
    so callers take the size from the array. A grey JPEG is its luma channel; other encodings are
    converted from BGR (``cv2.COLOR_BGR2GRAY``). Callers count the ``None`` frames (undecodable images are
    reported, never fatal).
    """
    import cv2

    if reduction not in JPEG_REDUCTIONS:
        raise ConfigError(f"decode_frame: reduction {reduction} is not one of {JPEG_REDUCTIONS}")

    try:
        if image is None and path is not None:
            with open(path, "rb") as fh:
                image = fh.read()
        if image is None:
            return None
        if encoding.startswith("raw:"):
            _, enc, step = encoding.split(":")
            ch = _RAW_CHANNELS.get(enc)
            if ch is None:
                return None
            buf = np.frombuffer(image, np.uint8)
            rows = buf[: int(step) * height].reshape(height, int(step))[:, : width * ch]
            img = rows.reshape(height, width, ch) if ch > 1 else rows.reshape(height, width)
            if enc in ("rgb8",):
                return _colour(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), grey)
            if enc in ("rgba8",):
                return _colour(cv2.cvtColor(img, cv2.COLOR_RGBA2BGR), grey)
            if enc in ("bgra8",):
                return _colour(cv2.cvtColor(img, cv2.COLOR_BGRA2BGR), grey)
            if ch == 1:
                return img.copy() if grey else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
            return _colour(np.ascontiguousarray(img), grey)
        buf = np.frombuffer(image, np.uint8)
        if image[:2] == _JPEG_MAGIC:
            img = cv2.imdecode(buf, _jpeg_flag(reduction, grey))
            return img if img is not None and img.size else None
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        if img is None or not img.size:
            return None
        return _colour(img, grey)
    except (OSError, ValueError, cv2.error) as exc:
        log.debug("frame decode failed: %s", exc)
        return None


def _jpeg_flag(reduction: int, grey: bool) -> int:
    """The ``cv2.imdecode`` flag of a JPEG decoded ``reduction`` times smaller, in colour or grey."""
    import cv2

    if reduction == 1:
        return cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR
    return getattr(cv2, f"IMREAD_REDUCED_{'GRAYSCALE' if grey else 'COLOR'}_{reduction}")


def _colour(bgr: np.ndarray, grey: bool) -> np.ndarray:
    """A BGR image as it is, or converted to grey."""
    import cv2

    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if grey else bgr
