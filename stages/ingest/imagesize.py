"""Image size from the header of an encoded image (JPEG, PNG, BMP, WebP), without decoding the pixels."""

from __future__ import annotations

import struct

_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def encoded_size(data: bytes) -> tuple[str, int, int] | None:
    """``(format, width, height)`` of a JPEG, PNG, BMP or WebP byte string, or ``None`` if the header is
    unreadable (or of another format)."""
    for reader in (_png, _jpeg, _bmp, _webp):
        size = reader(data)
        if size is not None:
            return size
    return None


def _png(data: bytes) -> tuple[str, int, int] | None:
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        w, h = struct.unpack(">II", data[16:24])
        return "png", int(w), int(h)
    return None


def _jpeg(data: bytes) -> tuple[str, int, int] | None:
    if data[:2] != b"\xff\xd8":
        return None
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        seg_len = struct.unpack(">H", data[i + 2:i + 4])[0]
        if marker in _SOF:
            if i + 9 > n:
                return None
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return "jpeg", int(w), int(h)
        i += 2 + seg_len
    return None


def _bmp(data: bytes) -> tuple[str, int, int] | None:
    """Windows bitmap: BITMAPCOREHEADER (12 bytes, 16-bit size) or BITMAPINFOHEADER and later (32-bit, a
    negative height is a top-down bitmap)."""
    if data[:2] != b"BM" or len(data) < 26:
        return None
    dib = struct.unpack("<I", data[14:18])[0]
    if dib == 12:
        w, h = struct.unpack("<HH", data[18:22])
    elif dib >= 40:
        w, h = struct.unpack("<ii", data[18:26])
    else:
        return None
    return "bmp", abs(int(w)), abs(int(h))


def _webp(data: bytes) -> tuple[str, int, int] | None:
    """WebP: lossy (VP8 key frame), lossless (VP8L) or extended (VP8X canvas)."""
    if len(data) < 30 or data[:4] != b"RIFF" or data[8:12] != b"WEBP":
        return None
    chunk = data[12:16]
    if chunk == b"VP8 " and data[23:26] == b"\x9d\x01\x2a":
        w, h = struct.unpack("<HH", data[26:30])
        return "webp", int(w & 0x3FFF), int(h & 0x3FFF)
    if chunk == b"VP8L" and data[20] == 0x2F:
        bits = int.from_bytes(data[21:25], "little")
        return "webp", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8X":
        return "webp", int.from_bytes(data[24:27], "little") + 1, int.from_bytes(data[27:30], "little") + 1
    return None
