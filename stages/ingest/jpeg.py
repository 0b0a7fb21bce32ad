"""Whether a JPEG byte string is whole: the marker structure libjpeg checks, without decoding the pixels.

OpenCV's ``imdecode`` hides libjpeg's warnings ("Premature end of JPEG file", "Corrupt JPEG data: found
marker 0xd3 instead of RST1") and returns a partly grey image, so ingest checks the structure itself: the
header segments fit in the data, the entropy-coded data holds no marker a scan may not contain, restart
markers come in sequence, and the end-of-image marker (EOI, ``FF D9``) is there. A flipped bit inside the
entropy-coded data keeps this structure and is not found here (only a full decode could find it).
"""

from __future__ import annotations

import numpy as np

_RST = range(0xD0, 0xD8)
_SEGMENTS_BETWEEN_SCANS = {0xC4, 0xCC, 0xDB, 0xDD, 0xFE, *range(0xE0, 0xF0)}
"""markers a progressive or multi-scan JPEG may carry between its scans (tables, restart interval, comments,
application data); each has a 2-byte length"""


def jpeg_damage(data: bytes) -> str | None:
    """A short libjpeg-style description of what is broken in the JPEG ``data``, or ``None`` if it is whole."""
    i = _scan_start(data)
    if isinstance(i, str):
        return i
    buf = np.frombuffer(data, np.uint8)
    expected_rst = 0
    while True:
        at = _next_marker(buf, i)
        if at is None:
            return "Premature end of JPEG file (no end-of-image marker)"
        marker = int(buf[at + 1])
        if marker in _RST:
            if marker - 0xD0 != expected_rst:
                return f"Corrupt JPEG data: found marker 0x{marker:02x} instead of RST{expected_rst}"
            expected_rst = (expected_rst + 1) % 8
            i = at + 2
            continue
        if marker == 0xD9:
            return None
        if marker not in _SEGMENTS_BETWEEN_SCANS and marker != 0xDA:
            return f"Corrupt JPEG data: marker 0x{marker:02x} inside the compressed data at byte {at}"
        end = _segment_end(data, at)
        if end is None:
            return "Premature end of JPEG file (in a marker segment)"
        i, expected_rst = end, (0 if marker == 0xDA else expected_rst)


def _scan_start(data: bytes) -> int | str:
    """The offset of the first scan's entropy-coded data (after SOI, the header segments and SOS), or what
    is wrong with the header."""
    if data[:2] != b"\xff\xd8":
        return "Not a JPEG file (no start-of-image marker)"
    i, n = 2, len(data)
    while True:
        if i + 2 > n:
            return "Premature end of JPEG file (in the header)"
        if data[i] != 0xFF:
            return f"Corrupt JPEG data: byte 0x{data[i]:02x} at byte {i} where a marker belongs"
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0xD9:
            return "Corrupt JPEG data: end-of-image marker before any image data"
        end = _segment_end(data, i)
        if end is None:
            return "Premature end of JPEG file (in the header)"
        if marker == 0xDA:
            return end
        i = end


def _segment_end(data: bytes, at: int) -> int | None:
    """The offset after the length-prefixed marker segment starting at ``at`` (None: it runs past the data)."""
    if at + 4 > len(data):
        return None
    length = (data[at + 2] << 8) | data[at + 3]
    end = at + 2 + length
    return end if length >= 2 and end <= len(data) else None


def _next_marker(buf: np.ndarray, start: int) -> int | None:
    """The offset of the next marker (``FF`` followed by neither a stuffed ``00`` nor a fill ``FF``) at or after
    ``start``."""
    tail = buf[start:]
    if tail.size < 2:
        return None
    ff = np.flatnonzero(tail[:-1] == 0xFF)
    nxt = tail[ff + 1]
    real = ff[(nxt != 0x00) & (nxt != 0xFF)]
    return int(start + real[0]) if real.size else None
