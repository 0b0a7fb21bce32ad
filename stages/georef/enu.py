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
    """EPSG code of the WGS84 / UTM zone containing the point (Norway and Svalbard exceptions included)."""
    from pyproj.aoi import AreaOfInterest
    from pyproj.database import query_utm_crs_info

    infos = query_utm_crs_info(datum_name="WGS 84",
                               area_of_interest=AreaOfInterest(lon_deg, lat_deg, lon_deg, lat_deg))
    codes = sorted(int(i.code) for i in infos if i.auth_name == "EPSG" and i.name.startswith("WGS 84 / UTM"))
    if codes:
        hemi = 32600 if lat_deg >= 0 else 32700
        same = [c for c in codes if c // 100 * 100 == hemi]
        return (same or codes)[0]
    zone = int((lon_deg + 180.0) // 6.0) % 60 + 1
    return (32600 if lat_deg >= 0 else 32700) + zone
