"""Approximate solar position (azimuth, elevation) from UTC time and location.

Uses the standard low-precision formulas for the sun's declination and the
equation of time (fractional-year Fourier series), accurate to a fraction of
a degree, which is all the shading needs.
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

import numpy as np


def sun_direction(stamp_ns: int, latitude_deg: float, longitude_deg: float) -> tuple[np.ndarray, float, float]:
    """Unit vector towards the sun in ENU, its azimuth (clockwise from north) and elevation [deg]."""
    t = datetime.fromtimestamp(stamp_ns / 1e9, tz=timezone.utc)
    day = t.timetuple().tm_yday
    hours = t.hour + t.minute / 60 + t.second / 3600
    g = 2 * math.pi / 365.0 * (day - 1 + (hours - 12) / 24)  # fractional year [rad]
    eqt = 229.18 * (0.000075 + 0.001868 * math.cos(g) - 0.032077 * math.sin(g) - 0.014615 * math.cos(2 * g)
                    - 0.040849 * math.sin(2 * g))  # equation of time [min]
    decl = (0.006918 - 0.399912 * math.cos(g) + 0.070257 * math.sin(g) - 0.006758 * math.cos(2 * g)
            + 0.000907 * math.sin(2 * g) - 0.002697 * math.cos(3 * g) + 0.00148 * math.sin(3 * g))
    solar_min = hours * 60 + eqt + 4 * longitude_deg
    ha = math.radians(solar_min / 4 - 180)  # hour angle
    lat = math.radians(latitude_deg)
    cos_zen = math.sin(lat) * math.sin(decl) + math.cos(lat) * math.cos(decl) * math.cos(ha)
    zen = math.acos(max(-1.0, min(1.0, cos_zen)))
    el = math.pi / 2 - zen
    # azimuth clockwise from north
    az = math.atan2(math.sin(ha), math.cos(ha) * math.sin(lat) - math.tan(decl) * math.cos(lat)) + math.pi
    v = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    return v, math.degrees(az) % 360.0, math.degrees(el)
