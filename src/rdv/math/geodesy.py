"""WGS-84 geodetic coordinates ↔ local tangent-plane frames (NED and ENU). Pure math.

Conventions (SI throughout):

* Geodetic point: latitude ``lat_rad`` and longitude ``lon_rad`` in radians, height
  ``alt_m`` in metres above the WGS-84 ellipsoid. The bridge has no geoid model, so
  "MSL" altitude and ellipsoidal height are the same number here (JSBSim's own sea level
  differs from the ellipsoid by millimetres).
* Local frames are tangent planes at a geodetic origin: NED (north, east, down) and ENU
  (east, north, up), metres. The conversion goes through ECEF exactly, so it stays right
  over the several kilometres a swarm spans (a flat-earth approximation drifts by metres
  over ten kilometres).

Functions accept Python floats and return tuples of floats; they are cheap enough to call
at telemetry rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "WGS84_A_M",
    "WGS84_E2",
    "WGS84_F",
    "GeodeticPoint",
    "ecef_to_geodetic",
    "enu_to_geodetic",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "geodetic_to_ned",
    "ned_to_geodetic",
]

WGS84_A_M = 6378137.0                      # semi-major axis
WGS84_F = 1.0 / 298.257223563              # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)       # first eccentricity squared
_B_M = WGS84_A_M * (1.0 - WGS84_F)         # semi-minor axis
_EP2 = (WGS84_A_M**2 - _B_M**2) / _B_M**2  # second eccentricity squared


@dataclass(frozen=True, slots=True)
class GeodeticPoint:
    """A WGS-84 point: latitude, longitude (rad), height above the ellipsoid (m)."""

    lat_rad: float
    lon_rad: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_rad) and math.isfinite(self.lon_rad)
                and math.isfinite(self.alt_m)):
            raise ValueError(f"geodetic point must be finite, got {self}")
        if abs(self.lat_rad) > math.pi / 2:
            raise ValueError(f"latitude must be within ±π/2 rad, got {self.lat_rad}")

    @classmethod
    def from_degrees(cls, lat_deg: float, lon_deg: float, alt_m: float = 0.0
                     ) -> GeodeticPoint:
        return cls(math.radians(lat_deg), math.radians(lon_deg), alt_m)


def geodetic_to_ecef(lat_rad: float, lon_rad: float, alt_m: float
                     ) -> tuple[float, float, float]:
    """Geodetic → Earth-centred Earth-fixed (x, y, z), metres."""
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sl * sl)  # prime-vertical radius
    r = (n + alt_m) * cl
    return r * math.cos(lon_rad), r * math.sin(lon_rad), (n * (1.0 - WGS84_E2) + alt_m) * sl


def ecef_to_geodetic(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """ECEF → geodetic (lat_rad, lon_rad, alt_m).

    Bowring's parametric-latitude start and two Newton-like refinements of the latitude;
    sub-millimetre for any point from the Earth's centre region outwards to orbit heights.
    """
    lon = math.atan2(y_m, x_m)
    p = math.hypot(x_m, y_m)
    if p < 1e-9:  # on the polar axis
        lat = math.copysign(math.pi / 2, z_m)
        return lat, lon, abs(z_m) - _B_M
    # Bowring (1976): one closed-form step is already ~0.1 mm at aircraft heights.
    beta = math.atan2(z_m * WGS84_A_M, p * _B_M)
    for _ in range(2):
        sb, cb = math.sin(beta), math.cos(beta)
        lat = math.atan2(z_m + _EP2 * _B_M * sb**3, p - WGS84_E2 * WGS84_A_M * cb**3)
        beta = math.atan2((1.0 - WGS84_F) * math.sin(lat), math.cos(lat))
    sl, cl = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sl * sl)
    # Height: stable form valid at all latitudes.
    alt = p * cl + z_m * sl - WGS84_A_M * WGS84_A_M / n
    return lat, lon, alt


def geodetic_to_ned(lat_rad: float, lon_rad: float, alt_m: float, origin: GeodeticPoint
                    ) -> tuple[float, float, float]:
    """Geodetic point → (north, east, down) metres in the tangent plane at ``origin``."""
    x, y, z = geodetic_to_ecef(lat_rad, lon_rad, alt_m)
    x0, y0, z0 = geodetic_to_ecef(origin.lat_rad, origin.lon_rad, origin.alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    sl, cl = math.sin(origin.lat_rad), math.cos(origin.lat_rad)
    so, co = math.sin(origin.lon_rad), math.cos(origin.lon_rad)
    east = -so * dx + co * dy
    north = -sl * co * dx - sl * so * dy + cl * dz
    up = cl * co * dx + cl * so * dy + sl * dz
    return north, east, -up


def ned_to_geodetic(north_m: float, east_m: float, down_m: float, origin: GeodeticPoint
                    ) -> tuple[float, float, float]:
    """(north, east, down) metres at ``origin`` → geodetic (lat_rad, lon_rad, alt_m)."""
    sl, cl = math.sin(origin.lat_rad), math.cos(origin.lat_rad)
    so, co = math.sin(origin.lon_rad), math.cos(origin.lon_rad)
    up = -down_m
    dx = -sl * co * north_m - so * east_m + cl * co * up
    dy = -sl * so * north_m + co * east_m + cl * so * up
    dz = cl * north_m + sl * up
    x0, y0, z0 = geodetic_to_ecef(origin.lat_rad, origin.lon_rad, origin.alt_m)
    return ecef_to_geodetic(x0 + dx, y0 + dy, z0 + dz)


def geodetic_to_enu(lat_rad: float, lon_rad: float, alt_m: float, origin: GeodeticPoint
                    ) -> tuple[float, float, float]:
    """Geodetic point → (east, north, up) metres in the tangent plane at ``origin``."""
    n, e, d = geodetic_to_ned(lat_rad, lon_rad, alt_m, origin)
    return e, n, -d


def enu_to_geodetic(east_m: float, north_m: float, up_m: float, origin: GeodeticPoint
                    ) -> tuple[float, float, float]:
    """(east, north, up) metres at ``origin`` → geodetic (lat_rad, lon_rad, alt_m)."""
    return ned_to_geodetic(north_m, east_m, -up_m, origin)
