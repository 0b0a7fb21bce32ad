"""Coordinates of the run in its three frames: local ENU, WGS84, and the projected CRS used for GIS.

ENU <-> WGS84 goes through the geodetic origin in ``georef.json`` (pymap3d);
WGS84 <-> projected through pyproj with ``always_xy`` (longitude/easting first).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from schemas.reports.common import GeodeticOrigin
from stages.georef.enu import enu_to_geodetic, geodetic_to_enu


@dataclass(frozen=True)
class RunFrames:
    """The run's origin ``(lat_deg, lon_deg, h_m)`` and projected CRS, with vectorised conversions."""

    origin: tuple[float, float, float]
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
