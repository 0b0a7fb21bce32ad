"""The run's frames (stages.common.frames): moving ENU points between origins, parsing origins, RunFrames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.errors import InputDataError
from schemas.reports.common import GeodeticOrigin
from stages.common.frames import RunFrames, enu_to_geodetic, geodetic_to_enu, parse_origin, reframe

# a point of the demo's latitude band; the tolerances below do not depend on where it is
A = (-28.51, -50.88, 950.0)
# double precision carries about 1e-9 m at the ~6.4e6 m of ECEF coordinates; two geodetic conversions
# and their trigonometry lose a few orders of that, so 1e-6 m bounds the rounding with room to spare
ROUNDING_M = 1e-6


def test_the_other_origin_lands_on_zero_and_back():
    b_llh = enu_to_geodetic(np.array([[120.0, -45.0, 3.0]]), A)[0]
    b = tuple(float(v) for v in b_llh)
    np.testing.assert_allclose(reframe(np.array([[120.0, -45.0, 3.0]]), A, b), [[0.0, 0.0, 0.0]], atol=ROUNDING_M)
    np.testing.assert_allclose(reframe(np.zeros((1, 3)), b, A), [[120.0, -45.0, 3.0]], atol=ROUNDING_M)


def test_a_higher_origin_lowers_every_point_by_the_height_difference():
    up = (A[0], A[1], A[2] + 10.0)
    xyz = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.5]])
    np.testing.assert_allclose(reframe(xyz, A, up), xyz - [0.0, 0.0, 10.0], atol=ROUNDING_M)


def test_same_origin_is_the_identity_and_empty_stays_empty():
    xyz = np.array([[1.0, 2.0, 3.0], [-400.0, 250.0, -2.0]])
    np.testing.assert_allclose(reframe(xyz, A, A), xyz, atol=ROUNDING_M)
    assert reframe(np.zeros((0, 3)), A, A).shape == (0, 3)


offset = st.floats(-2000.0, 2000.0)


@settings(max_examples=100, deadline=None)
@given(offset, offset, st.floats(-50.0, 50.0), st.floats(-0.01, 0.01), st.floats(-0.01, 0.01))
def test_reframe_round_trip_and_agrees_with_wgs84(e, n, u, dlat, dlon):
    b = (A[0] + dlat, A[1] + dlon, A[2] - 30.0)
    xyz = np.array([[e, n, u]])
    there = reframe(xyz, A, b)
    np.testing.assert_allclose(reframe(there, b, A), xyz, atol=ROUNDING_M)
    llh = enu_to_geodetic(xyz, A)
    np.testing.assert_allclose(there, geodetic_to_enu(llh[:, 0], llh[:, 1], llh[:, 2], b), atol=ROUNDING_M)


def test_parse_origin_names_the_file_and_field():
    assert parse_origin({"latitude_deg": 1, "longitude_deg": "2.5", "altitude_m": 3.0}, "x.json") == (1.0, 2.5, 3.0)
    with pytest.raises(InputDataError, match=r"scene.json: .*'altitude_m'"):
        parse_origin({"latitude_deg": 1.0, "longitude_deg": 2.0}, "scene.json")
    with pytest.raises(InputDataError, match="georef.json"):
        parse_origin({"latitude_deg": "north", "longitude_deg": 2.0, "altitude_m": 0.0}, "georef.json")


def test_run_frames_from_the_typed_georef_origin():
    origin = GeodeticOrigin(latitude_deg=A[0], longitude_deg=A[1], altitude_m=A[2])
    f = RunFrames.from_origin(origin, 32722)
    assert f.origin == A and f.crs_epsg == 32722


def test_projected_round_trip_through_the_origin():
    f = RunFrames(A, 32722)
    enu = np.array([[0.0, 0.0, 0.0], [35.0, -12.0, 0.0]])
    en = f.enu_to_projected(enu)
    # UTM distances are ENU distances at the origin's height h brought down to the ellipsoid (R / (R + h))
    # and scaled by k0 = 0.9996 near the central meridian (-51 deg, 12 km away: k grows by x^2 / (2 R^2)
    # < 2e-6); R varies by 0.3 % over the ellipsoid, < 1e-6 of the ratio, so rel 1e-5 holds
    R = 6.371e6
    d_enu = np.linalg.norm(enu[1, :2] - enu[0, :2])
    assert np.linalg.norm(en[1] - en[0]) == pytest.approx(d_enu * 0.9996 * R / (R + A[2]), rel=1e-5)
    back = f.projected_to_enu(en[:, 0], en[:, 1], up_m=0.0)
    # the plane of constant ellipsoidal height curves below the ENU plane by d^2 / (2 R), < 0.2 mm at 37 m
    np.testing.assert_allclose(back[:, :2], enu[:, :2], atol=1e-6)
    np.testing.assert_allclose(back[:, 2], enu[:, 2], atol=d_enu ** 2 / (2 * 6.3e6) + ROUNDING_M)
