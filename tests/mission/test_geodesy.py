"""WGS-84 geodetic <-> ECEF <-> local ENU: round trips, known values, shapes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

from flightstack.mission.geodesy import (
    WGS84_A_M,
    WGS84_B_M,
    WGS84_E2,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
    meridian_radius_m,
    prime_vertical_radius_m,
)

HOME = (47.397742, 8.545594, 488.0)  # PX4's default SITL home (Zurich), alt AMSL [m]

lats = st.floats(-90.0, 90.0)
lons = st.floats(-180.0, 180.0)
alts = st.floats(-1000.0, 50_000.0)
offsets = st.floats(-20_000.0, 20_000.0)


def test_wgs84_constants():
    assert WGS84_B_M == pytest.approx(6356752.314245, abs=1e-6)
    assert WGS84_E2 == pytest.approx(6.69437999014e-3, rel=1e-11)


def test_known_ecef_points():
    pts = geodetic_to_ecef([[0.0, 0.0, 0.0], [0.0, 90.0, 100.0], [90.0, 0.0, 0.0], [-90.0, 0.0, 10.0]])
    expected = [[WGS84_A_M, 0, 0], [0, WGS84_A_M + 100, 0], [0, 0, WGS84_B_M], [0, 0, -WGS84_B_M - 10]]
    np.testing.assert_allclose(pts, expected, atol=1e-6)
    np.testing.assert_allclose(ecef_to_geodetic(expected)[:, [0, 2]], [[0, 0], [0, 100], [90, 0], [-90, 10]],
                               atol=1e-9)


@given(lats, lons, alts)
def test_geodetic_ecef_round_trip_below_a_millimetre(lat, lon, alt):
    lla = np.array([lat, lon, alt])
    back = ecef_to_geodetic(geodetic_to_ecef(lla))
    assert np.linalg.norm(geodetic_to_ecef(back) - geodetic_to_ecef(lla)) < 1e-3
    assert abs(back[2] - alt) < 1e-3
    assert abs(back[0] - lat) < 1e-9


@given(offsets, offsets, st.floats(-500.0, 5000.0), lats.filter(lambda v: abs(v) < 89.9), lons)
def test_enu_round_trip_below_a_millimetre(e, n, u, home_lat, home_lon):
    home = (home_lat, home_lon, 300.0)
    enu = np.array([e, n, u])
    back = geodetic_to_enu(enu_to_geodetic(enu, home), home)
    assert np.linalg.norm(back - enu) < 1e-3


def test_home_is_the_origin():
    np.testing.assert_allclose(geodetic_to_enu(HOME, HOME), [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(enu_to_geodetic([0, 0, 0], HOME), HOME, atol=1e-9)


def test_altitude_is_up():
    np.testing.assert_allclose(geodetic_to_enu([HOME[0], HOME[1], HOME[2] + 25.0], HOME), [0, 0, 25.0], atol=1e-6)
    lla = enu_to_geodetic([0.0, 0.0, -40.0], HOME)
    np.testing.assert_allclose(lla, [HOME[0], HOME[1], HOME[2] - 40.0], atol=1e-9)


def test_a_point_1000_m_north_along_the_meridian():
    """The point whose meridian arc from home is 1000 m (at home's height) lies 1000 m north in ENU.

    The arc s = integral M(phi) dphi (M the meridian radius) is computed independently by
    quadrature. In the tangent plane the chord's north component is s (1 - O(s^2 / M^2)) and it
    drops below the plane by s^2 / (2 (M + h)).
    """
    lat0, h = HOME[0], HOME[2]

    def arc(lat_deg: float) -> float:
        return quad(lambda p: float(meridian_radius_m(np.degrees(p))) + h, np.radians(lat0), np.radians(lat_deg))[0]

    lat1 = brentq(lambda lat: arc(lat) - 1000.0, lat0, lat0 + 0.1, xtol=1e-14)
    enu = geodetic_to_enu([lat1, HOME[1], h], HOME)
    drop = 1000.0**2 / (2.0 * (float(meridian_radius_m(lat0)) + h))
    np.testing.assert_allclose(enu, [0.0, 1000.0, -drop], atol=1e-3)
    # and the inverse: 1000 m north on the tangent plane, raised by the drop, is that latitude
    lla = enu_to_geodetic([0.0, 1000.0, -drop], HOME)
    assert abs(np.radians(lla[0] - lat1) * float(meridian_radius_m(lat0))) < 1e-3
    assert abs(lla[2] - h) < 1e-3


def test_a_point_east_of_home_on_the_same_parallel():
    """Same latitude and height, longitude + dl: closed form from the ECEF formulas."""
    lat0, lon0, h = HOME
    dl = np.radians(0.01)
    r = float(prime_vertical_radius_m(lat0)) + h
    p0 = np.radians(lat0)
    expected = [r * np.cos(p0) * np.sin(dl),
                r * np.sin(p0) * np.cos(p0) * (1.0 - np.cos(dl)),
                -r * np.cos(p0) ** 2 * (1.0 - np.cos(dl))]
    enu = geodetic_to_enu([lat0, lon0 + 0.01, h], HOME)
    np.testing.assert_allclose(enu, expected, atol=1e-6)
    assert enu[0] == pytest.approx(754.96, abs=0.01)  # (N + h) cos(lat) * 0.01 deg, N = 6389.7 km here
    assert enu[1] > 0 and enu[2] < 0  # the parallel curves north of, and below, the tangent plane


def test_vectorized_shapes():
    rng = np.random.default_rng(1)
    enu = rng.uniform(-1000, 1000, (2, 5, 3))
    lla = enu_to_geodetic(enu, HOME)
    assert lla.shape == (2, 5, 3)
    np.testing.assert_allclose(geodetic_to_enu(lla, HOME), enu, atol=1e-6)
    for i in range(2):
        for j in range(5):
            np.testing.assert_allclose(enu_to_geodetic(enu[i, j], HOME), lla[i, j], atol=1e-12)


@pytest.mark.parametrize("home", [(0.0, 0.0), (91.0, 0.0, 0.0), (np.nan, 0.0, 0.0)])
def test_bad_home(home):
    with pytest.raises(ValueError, match="home"):
        geodetic_to_enu([0.0, 0.0, 0.0], home)


def test_bad_point_shape():
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        geodetic_to_enu([1.0, 2.0], HOME)
