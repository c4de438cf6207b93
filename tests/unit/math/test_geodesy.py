"""WGS-84 geodetic ↔ ECEF ↔ local NED/ENU (rdv.math.geodesy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.math.geodesy import (
    WGS84_A_M,
    WGS84_E2,
    WGS84_F,
    GeodeticPoint,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
    geodetic_to_ned,
    ned_to_geodetic,
)

pytestmark = pytest.mark.unit


def test_ecef_of_reference_points() -> None:
    x, y, z = geodetic_to_ecef(0.0, 0.0, 0.0)
    assert (x, y, z) == pytest.approx((WGS84_A_M, 0.0, 0.0), abs=1e-6)
    x, y, z = geodetic_to_ecef(math.pi / 2, 0.0, 0.0)
    assert z == pytest.approx(WGS84_A_M * (1 - WGS84_F), abs=1e-6)
    assert math.hypot(x, y) == pytest.approx(0.0, abs=1e-6)
    x, y, z = geodetic_to_ecef(0.0, math.pi / 2, 100.0)
    assert (x, y, z) == pytest.approx((0.0, WGS84_A_M + 100.0, 0.0), abs=1e-6)


@pytest.mark.parametrize("lat_deg, lon_deg, alt_m", [
    (0.0, 0.0, 0.0), (47.3977, 8.5456, 488.0), (-33.9, 151.2, 3000.0),
    (89.9, -179.0, 100.0), (-89.99, 45.0, 10.0), (12.0, 179.999, -50.0), (60.0, 30.0, 4e5)])
def test_ecef_round_trip(lat_deg: float, lon_deg: float, alt_m: float) -> None:
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    lat2, lon2, alt2 = ecef_to_geodetic(*geodetic_to_ecef(lat, lon, alt_m))
    assert lat2 == pytest.approx(lat, abs=1e-11)
    assert math.remainder(lon2 - lon, 2 * math.pi) == pytest.approx(0.0, abs=1e-11)
    assert alt2 == pytest.approx(alt_m, abs=1e-4)


def test_pole_is_handled() -> None:
    lat, _, alt = ecef_to_geodetic(0.0, 0.0, WGS84_A_M * (1 - WGS84_F) + 10.0)
    assert lat == pytest.approx(math.pi / 2)
    assert alt == pytest.approx(10.0, abs=1e-6)


def test_ned_matches_meridian_and_parallel_arcs_at_equator() -> None:
    origin = GeodeticPoint(0.0, 0.0, 0.0)
    d = math.radians(0.01)
    n, e, dn = geodetic_to_ned(d, 0.0, 0.0, origin)
    meridian_radius = WGS84_A_M * (1 - WGS84_E2)          # M at the equator
    assert n == pytest.approx(meridian_radius * d, abs=0.01)  # 1105.74 m
    assert e == pytest.approx(0.0, abs=1e-6)
    assert dn > 0.0          # the ellipsoid curves away below the tangent plane
    n, e, dn = geodetic_to_ned(0.0, d, 0.0, origin)
    assert e == pytest.approx(WGS84_A_M * d, abs=0.01)     # 1113.19 m
    assert n == pytest.approx(0.0, abs=1e-6)
    n, e, dn = geodetic_to_ned(0.0, 0.0, 123.0, origin)
    assert (n, e, dn) == pytest.approx((0.0, 0.0, -123.0), abs=1e-6)


def test_ned_agrees_with_flat_earth_locally() -> None:
    origin = GeodeticPoint.from_degrees(47.0, 8.0, 500.0)
    lat0 = origin.lat_rad
    s = math.sin(lat0)
    m_radius = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s) ** 1.5
    n_radius = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s * s)
    dlat, dlon = 300.0 / m_radius, 400.0 / (n_radius * math.cos(lat0))
    n, e, d = geodetic_to_ned(lat0 + dlat, origin.lon_rad + dlon, 520.0, origin)
    assert n == pytest.approx(300.0, abs=0.05)
    assert e == pytest.approx(400.0, abs=0.05)
    assert d == pytest.approx(-20.0, abs=0.05)


def test_ned_round_trip_over_a_swarm_sized_area() -> None:
    rng = np.random.default_rng(5)
    origin = GeodeticPoint.from_degrees(-35.36, 149.16, 580.0)
    for n, e, d in rng.uniform([-2e4, -2e4, -3000], [2e4, 2e4, 100], size=(50, 3)):
        lat, lon, alt = ned_to_geodetic(n, e, d, origin)
        assert geodetic_to_ned(lat, lon, alt, origin) == pytest.approx((n, e, d), abs=1e-5)


def test_enu_is_ned_relabelled() -> None:
    origin = GeodeticPoint.from_degrees(10.0, 20.0, 0.0)
    lat, lon, alt = math.radians(10.01), math.radians(20.02), 900.0
    n, e, d = geodetic_to_ned(lat, lon, alt, origin)
    assert geodetic_to_enu(lat, lon, alt, origin) == pytest.approx((e, n, -d))
    assert enu_to_geodetic(e, n, -d, origin) == pytest.approx((lat, lon, alt), abs=1e-9)


def test_geodetic_point_validates() -> None:
    with pytest.raises(ValueError):
        GeodeticPoint(2.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        GeodeticPoint(0.0, float("nan"), 0.0)
