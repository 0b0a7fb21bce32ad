"""What is wrong with one camera frame, found at ingest without decoding its pixels.

A frame with a problem is kept (detect counts what it cannot decode) but flagged in the ingest report, and
it does not count as usable for ``ingest.min_usable_frame_share``.
"""

from __future__ import annotations

from stages.common.images import RAW_ENCODINGS
from stages.ingest.imagesize import encoded_size
from stages.ingest.jpeg import jpeg_damage


def encoded_frame(data: bytes, declared: str) -> tuple[str, int, int, tuple[str, str] | None]:
    """``(format, width, height, problem)`` of an encoded image (a CompressedImage's data or a frame file);
    ``declared`` is the format the source names (the message's ``format`` or the file suffix).
    ``problem`` is ``(reason, detail)`` or ``None``."""
    size = encoded_size(data)
    if size is None:
        what = "empty image data" if not data else f"unreadable image header (first bytes {data[:8].hex()})"
        return declared or "unknown", 0, 0, ("unreadable_image_header", what)
    fmt, w, h = size
    damage = jpeg_damage(data) if fmt == "jpeg" else None
    return fmt, w, h, (None if damage is None else ("damaged_jpeg", damage))


def raw_frame_problem(encoding: str) -> tuple[str, str] | None:
    """The problem of a raw sensor_msgs/Image with ``encoding``: ``None`` when detect can decode it."""
    if encoding in RAW_ENCODINGS:
        return None
    return "unsupported_encoding", f"encoding {encoding!r} (supported: {', '.join(sorted(RAW_ENCODINGS))})"


def size_problem(width: int, height: int, camera: dict | None) -> tuple[str, str] | None:
    """A frame whose size differs from the CameraInfo's: its intrinsics do not apply to it."""
    if camera is None or (width, height) == (camera["width_px"], camera["height_px"]) or not width:
        return None
    return ("size_differs_from_camera_info",
            f"image {width}x{height} px, CameraInfo {camera['width_px']}x{camera['height_px']} px")
