"""Geodetic (WGS84) <-> local ENU conversions and the UTM zone of a point."""

from __future__ import annotations

import numpy as np


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: tuple[float, float, float]) -> np.ndarray:
    """ENU coordinates ``(N, 3)`` [m] of WGS84 points relative to ``origin = (lat, lon, h)``."""
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                   np.asarray(alt_m, float), *origin)
    return np.stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)], axis=-1)


def enu_to_geodetic(enu: np.ndarray, origin: tuple[float, float, float]) -> np.ndarray:
    """WGS84 ``(lat_deg, lon_deg, h_m)`` ``(N, 3)`` of ENU points ``(N, 3)`` relative to ``origin``."""
    import pymap3d

    enu = np.asarray(enu, float).reshape(-1, 3)
    lat, lon, h = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], *origin)
    return np.stack([lat, lon, h], axis=-1)


def utm_epsg(lat_deg: float, lon_deg: float) -> int:
    """EPSG code of the WGS84 / UTM zone containing the point, with the Norway and Svalbard exceptions."""
    lon = (lon_deg + 180.0) % 360.0 - 180.0
    zone = int((lon + 180.0) // 6.0) + 1
    if 56.0 <= lat_deg < 64.0 and 3.0 <= lon < 12.0:
        zone = 32
    elif 72.0 <= lat_deg < 84.0 and 0.0 <= lon < 42.0:
        zone = 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return (32600 if lat_deg >= 0 else 32700) + min(zone, 60)
