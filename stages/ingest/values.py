"""Values that cannot be true, refused where they enter the pipeline: a stamp beyond int64, a latitude of 999,
an infinite altitude, a camera with no pixels or NaN intrinsics. Each error names the file, the topic or row,
the field, the value and its unit.

NaN coordinates of a fix are not refused: ``sensor_msgs/NavSatFix`` reports NaN when the receiver has no fix,
and georef drops such fixes with a count.
"""

from __future__ import annotations

import math

from schemas.errors import InputDataError

MAX_STAMP_NS = 2**63 - 1
"""largest stamp a table can hold (int64 nanoseconds since the epoch, the year 2262) [ns]"""
ALTITUDE_RANGE_M = (-12_000.0, 100_000.0)
"""ellipsoidal heights a ground vehicle's fix can have, with margin: the deepest trench to the edge of space [m]"""


def check_stamp(stamp_ns: int, where: str, field: str) -> int:
    """``stamp_ns`` if it is a positive int64 stamp [ns], else :class:`InputDataError`."""
    if not 0 < stamp_ns <= MAX_STAMP_NS:
        raise InputDataError(f"{where}: {field} = {_short(stamp_ns)} ns is not a stamp: it must lie in "
                             f"(0, {MAX_STAMP_NS}] ns since the epoch")
    return stamp_ns


def check_fix(latitude: float, longitude: float, altitude: float, where: str) -> None:
    """Refuse a fix whose latitude [deg], longitude [deg] or altitude [m] is infinite or out of its range
    (NaN means "no fix" and passes)."""
    for field, value, (low, high), unit in (("latitude", latitude, (-90.0, 90.0), "deg"),
                                            ("longitude", longitude, (-180.0, 180.0), "deg"),
                                            ("altitude", altitude, ALTITUDE_RANGE_M, "m")):
        if not math.isnan(value) and not low <= value <= high:
            raise InputDataError(f"{where}: {field} = {value} {unit} is outside [{low:g}, {high:g}] {unit}: "
                                 f"not a GNSS fix")


def check_camera(camera: dict, where: str) -> dict:
    """``camera`` (a CAMERA row: ``fx_px``, ``fy_px``, ``cx_px``, ``cy_px``, ``width_px``, ``height_px``,
    ``distortion``) if every value is finite, the focal lengths positive and the image at least one pixel."""
    for key in ("fx_px", "fy_px", "cx_px", "cy_px"):
        v = float(camera[key])
        if not math.isfinite(v) or (key in ("fx_px", "fy_px") and v <= 0):
            need = "a positive finite" if key in ("fx_px", "fy_px") else "a finite"
            raise InputDataError(f"{where}: intrinsics {key[:2]} = {v} px must be {need} value")
    for key in ("width_px", "height_px"):
        if camera[key] < 1:
            raise InputDataError(f"{where}: intrinsics {key[:-3]} = {camera[key]} px: an image has at least one "
                                 f"pixel")
    if not all(math.isfinite(float(d)) for d in camera.get("distortion", [])):
        raise InputDataError(f"{where}: distortion coefficients {camera['distortion'][:8]} are not all finite")
    return camera


def image_side(value: float, where: str, key: str) -> int:
    """An image width or height given as a number: a positive whole number of pixels."""
    if not math.isfinite(value) or value != int(value) or not 1 <= value <= 1_000_000:
        raise InputDataError(f"{where}: intrinsics {key} = {value} px must be a whole number of pixels, 1 to "
                             f"1,000,000")
    return int(value)


def _short(value: object) -> str:
    text = str(value)
    return text if len(text) <= 30 else text[:27] + "..."
