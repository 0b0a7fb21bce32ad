"""Decoding the images of the ``frames`` artifact (JPEG/PNG bytes, raw sensor_msgs/Image, or a file path)."""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

_RAW_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8UC1": 1, "8UC3": 3}
RAW_ENCODINGS = frozenset(_RAW_CHANNELS)
"""the sensor_msgs/Image encodings :func:`decode_frame` decodes"""


def decode_frame(encoding: str, width: int, height: int, image: bytes | None, path: str | None) -> np.ndarray | None:
    """The frame as a BGR ``uint8`` array ``(H, W, 3)``, or ``None`` when it cannot be decoded.

    Callers count the ``None`` frames (undecodable images are reported, never fatal).
    """
    import cv2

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
                return cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
            if enc in ("rgba8",):
                return cv2.cvtColor(img, cv2.COLOR_RGBA2BGR)
            if enc in ("bgra8",):
                return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
            if ch == 1:
                return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
            return np.ascontiguousarray(img)
        img = cv2.imdecode(np.frombuffer(image, np.uint8), cv2.IMREAD_COLOR)
        return img if img is not None and img.size else None
    except (OSError, ValueError, cv2.error) as exc:
        log.debug("frame decode failed: %s", exc)
        return None
