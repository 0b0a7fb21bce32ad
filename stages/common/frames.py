"""The run's coordinate frames: local ENU at a geodetic origin, WGS84, and the projected CRS used for GIS.

ENU <-> WGS84 goes through a geodetic origin ``(lat_deg, lon_deg, h_m)`` (pymap3d), the run's in
``georef.json``, the synthetic twin's in its ``scene.json``; WGS84 <-> projected through pyproj with
``always_xy`` (longitude/easting first). :func:`reframe` moves ENU points between two origins.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydantic import ValidationError

from schemas.errors import InputDataError
from schemas.reports.common import GeodeticOrigin

Origin = tuple[float, float, float]
"""A geodetic origin: latitude [deg], longitude [deg], ellipsoidal height [m] (WGS84)."""


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: Origin) -> np.ndarray:
    """ENU coordinates ``(N, 3)`` [m] of WGS84 points relative to ``origin = (lat, lon, h)``."""
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                   np.asarray(alt_m, float), *origin)
    return np.stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)], axis=-1)


def enu_to_geodetic(enu: np.ndarray, origin: Origin) -> np.ndarray:
    """WGS84 ``(lat_deg, lon_deg, h_m)`` ``(N, 3)`` of ENU points ``(N, 3)`` [m] relative to ``origin``."""
    import pymap3d

    enu = np.asarray(enu, float).reshape(-1, 3)
    lat, lon, h = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], *origin)
    return np.stack([lat, lon, h], axis=-1)


def reframe(xyz: np.ndarray, src: Origin, dst: Origin) -> np.ndarray:
    """ENU points ``(N, 3)`` [m] at origin ``src`` as ENU points ``(N, 3)`` [m] at origin ``dst``, through WGS84."""
    g = enu_to_geodetic(xyz, src)
    if len(g) == 0:
        return np.zeros((0, 3))
    return geodetic_to_enu(g[:, 0], g[:, 1], g[:, 2], dst)


def parse_origin(record: Mapping, where: str) -> Origin:
    """The origin of an ``origin`` record (``latitude_deg``, ``longitude_deg``, ``altitude_m``) that is not in
    a typed report (the twin's ``scene.json``), read by the same model as the reports' origins.

    ``where`` names the file in the InputDataError raised for a missing or non-numeric field.
    """
    try:
        return GeodeticOrigin.model_validate(record).as_tuple()
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"]) or "origin"
        raise InputDataError(f"{where}: missing or invalid origin field '{field}' ({err['msg']}; needs "
                             "origin.latitude_deg, origin.longitude_deg, origin.altitude_m)") from None


def utm_epsg(lat_deg: float, lon_deg: float) -> int:
    """EPSG code of the WGS84 / UTM zone containing the point, with the Norway and Svalbard exceptions."""
    lon = (lon_deg + 180.0) % 360.0 - 180.0
    zone = int((lon + 180.0) // 6.0) + 1
    if 56.0 <= lat_deg < 64.0 and 3.0 <= lon < 12.0:
        zone = 32
    elif 72.0 <= lat_deg < 84.0 and 0.0 <= lon < 42.0:
        zone = 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return (32600 if lat_deg >= 0 else 32700) + min(zone, 60)


@dataclass(frozen=True)
class RunFrames:
    """The run's origin ``(lat_deg, lon_deg, h_m)`` and projected CRS, with vectorised conversions."""

    origin: Origin
    crs_epsg: int

    @classmethod
    def from_origin(cls, origin: GeodeticOrigin, crs_epsg: int) -> "RunFrames":
        """From the georef report's typed ``origin`` and ``crs_epsg``."""
        return cls(origin.as_tuple(), crs_epsg)

    @cached_property
    def _to_proj(self):
        from pyproj import Transformer

        return Transformer.from_crs(4326, self.crs_epsg, always_xy=True)

    def enu_to_wgs84(self, enu: np.ndarray) -> np.ndarray:
        """``(N, 3)`` ENU [m] -> ``(N, 3)`` latitude [deg], longitude [deg], ellipsoidal height [m]."""
        enu = np.asarray(enu, float).reshape(-1, 3)
        if len(enu) == 0:
            return np.zeros((0, 3))
        return enu_to_geodetic(enu, self.origin)

    def wgs84_to_enu(self, lat_deg, lon_deg, h_m) -> np.ndarray:
        """WGS84 points -> ``(N, 3)`` ENU [m]."""
        lat = np.atleast_1d(np.asarray(lat_deg, float))
        if len(lat) == 0:
            return np.zeros((0, 3))
        return geodetic_to_enu(lat, np.atleast_1d(lon_deg), np.atleast_1d(h_m), self.origin)

    def wgs84_to_projected(self, lat_deg, lon_deg) -> np.ndarray:
        """WGS84 latitude/longitude [deg] -> ``(N, 2)`` easting, northing [m] in the projected CRS."""
        lat = np.atleast_1d(np.asarray(lat_deg, float))
        if len(lat) == 0:
            return np.zeros((0, 2))
        e, n = self._to_proj.transform(np.atleast_1d(lon_deg), lat)
        return np.stack([e, n], axis=-1)

    def projected_to_wgs84(self, easting, northing) -> np.ndarray:
        """Projected easting/northing [m] -> ``(N, 2)`` latitude, longitude [deg]."""
        e = np.atleast_1d(np.asarray(easting, float))
        if len(e) == 0:
            return np.zeros((0, 2))
        lon, lat = self._to_proj.transform(e, np.atleast_1d(northing), direction="INVERSE")
        return np.stack([lat, lon], axis=-1)

    def enu_to_projected(self, enu: np.ndarray) -> np.ndarray:
        """``(N, 3)`` ENU [m] -> ``(N, 2)`` easting, northing [m]."""
        g = self.enu_to_wgs84(enu)
        return self.wgs84_to_projected(g[:, 0], g[:, 1])

    def projected_to_enu(self, easting, northing, up_m=0.0) -> np.ndarray:
        """Projected points at ENU height ``up_m`` -> ``(N, 3)`` ENU [m] (height relative to the origin's)."""
        ll = self.projected_to_wgs84(easting, northing)
        h = np.broadcast_to(np.asarray(up_m, float) + self.origin[2], (len(ll),))
        return self.wgs84_to_enu(ll[:, 0], ll[:, 1], h)
