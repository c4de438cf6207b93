"""Lateral navigation of the autopilot personalities: loiter, line and heading. Pure math.

The personalities' modes (LOITER, RTL, GUIDED, CRUISE, ...) turn a navigation goal into
a bank target through these functions; the bank then goes through the same inner loops
and envelope (:mod:`rdv.uav_bridge.inner_loops`) on both flight models, so JSBSim and
the point mass fly one controller.

The guidance law is the vector-field law for straight lines and orbits (Nelson, Barber,
McLain and Beard, "Vector Field Path Following for Miniature Air Vehicles", IEEE T-RO
23(3), 2007; also ch. 10 of Beard & McLain, *Small Unmanned Aircraft*, 2012). It is
nonlinear and globally convergent, and it has no special cases for "far from the circle"
or "inside it":

* **orbit** of centre c, radius R, direction λ (+1 clockwise, −1 counter-clockwise seen
  from above), aircraft at distance d and bearing φ from c (clockwise from north):
  χ_c = φ + λ·(π/2 + atan(k_orbit·(d − R)/R)). On the circle it is the tangent; far
  away it points at the centre (the aircraft flies straight to the point, then circles
  it); inside it points out.
* **line** through a with course χ_q, cross-track error e (positive right of the
  line): χ_c = χ_q − χ_∞·(2/π)·atan(k_path·e).

The commanded course is flown by :func:`rdv.uav_bridge.inner_loops.course_hold_bank`
(ψ̇ = k_χ·wrap(χ_c − χ) + feed-forward, bank = atan(V·ψ̇/g)); on an orbit the
feed-forward is the orbit's own turn rate λ·V_g/R, faded in near the circle.

Positions are flat-earth north/east metres about a reference point
(:func:`flat_ne_m`): over the few kilometres a guided leg spans the error is metres,
and the per-step cost is a few multiplications (the geodesy module's exact ECEF path is
kept for telemetry). Angles are NED: course and heading clockwise from north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdv.uav_bridge.inner_loops import G_MPS2, clamp, course_hold_bank, wrap_pi
from rdv.uav_bridge.state import AircraftState

__all__ = [
    "EARTH_RADIUS_M",
    "NavGains",
    "flat_ne_m",
    "heading_bank",
    "line_bank",
    "line_course",
    "orbit_bank",
    "orbit_course",
]

EARTH_RADIUS_M = 6_371_000.0


@dataclass(frozen=True, slots=True)
class NavGains:
    """Gains of the vector-field guidance (see the module docstring).

    k_orbit           orbit transition sharpness (dimensionless; the field bends over
                      about R/k_orbit either side of the circle).
    k_path_per_m      line transition sharpness, 1/m.
    course_inf_rad    χ_∞, the largest approach angle to a line.
    course_gain_per_s k_χ of the course hold.
    max_turn_rate_rps turn-rate limit of the course hold (the envelope limits the bank).
    """

    k_orbit: float = 2.0
    k_path_per_m: float = 1.0 / 150.0
    course_inf_rad: float = math.radians(60.0)
    course_gain_per_s: float = 0.35
    max_turn_rate_rps: float = 0.35


def flat_ne_m(lat_rad: float, lon_rad: float, ref_lat_rad: float, ref_lon_rad: float
              ) -> tuple[float, float]:
    """(north, east) metres of a point from a reference point, flat earth (equirectangular)."""
    north = (lat_rad - ref_lat_rad) * EARTH_RADIUS_M
    east = wrap_pi(lon_rad - ref_lon_rad) * EARTH_RADIUS_M * math.cos(ref_lat_rad)
    return north, east


def orbit_course(north_m: float, east_m: float, radius_m: float, clockwise: bool,
                 gains: NavGains) -> tuple[float, float]:
    """(commanded course χ_c rad, distance d m) for an orbit about the origin.

    ``north_m, east_m``: the aircraft relative to the orbit centre.
    """
    d = math.hypot(north_m, east_m)
    lam = 1.0 if clockwise else -1.0
    r = max(radius_m, 1.0)
    phi = math.atan2(east_m, north_m)
    return wrap_pi(phi + lam * (math.pi / 2 + math.atan(gains.k_orbit * (d - r) / r))), d


def orbit_bank(north_m: float, east_m: float, radius_m: float, clockwise: bool,
               s: AircraftState, gains: NavGains) -> float:
    """Bank (rad, right positive) that flies to and then around an orbit of ``radius_m``
    about the origin of (``north_m``, ``east_m``) (the aircraft's offset from the centre)."""
    chi_c, d = orbit_course(north_m, east_m, radius_m, clockwise, gains)
    r = max(radius_m, 1.0)
    near = clamp(1.0 - abs(d - r) / r, 0.0, 1.0)         # 1 on the circle, 0 from R away
    lam = 1.0 if clockwise else -1.0
    ff = near * lam * s.groundspeed_mps / r
    return course_hold_bank(chi_c, s, gain_per_s=gains.course_gain_per_s, turn_rate_ff_rps=ff,
                            max_turn_rate_rps=gains.max_turn_rate_rps)


def line_course(north_m: float, east_m: float, course_rad: float, gains: NavGains) -> float:
    """Commanded course onto the line through the origin with course ``course_rad``."""
    # Cross-track error: the aircraft's offset to the right of the line.
    cross = -math.sin(course_rad) * north_m + math.cos(course_rad) * east_m
    return wrap_pi(course_rad - gains.course_inf_rad * (2.0 / math.pi)
                   * math.atan(gains.k_path_per_m * cross))


def line_bank(north_m: float, east_m: float, course_rad: float, s: AircraftState,
              gains: NavGains) -> float:
    """Bank that captures and tracks the line through the origin with ``course_rad``."""
    return course_hold_bank(line_course(north_m, east_m, course_rad, gains), s,
                            gain_per_s=gains.course_gain_per_s,
                            max_turn_rate_rps=gains.max_turn_rate_rps)


def heading_bank(heading_cmd_rad: float, s: AircraftState, *, use_course: bool,
                 accel_limit_mps2: float, gain_per_s: float) -> float:
    """Bank that turns the heading (or the ground course) to ``heading_cmd_rad`` with a
    lateral acceleration of at most ``accel_limit_mps2``: ψ̇ ≤ a/V, so bank ≤ atan(a/g)."""
    v = max(s.airspeed_mps, 1.0)
    if use_course:
        return course_hold_bank(heading_cmd_rad, s, gain_per_s=gain_per_s,
                                max_turn_rate_rps=accel_limit_mps2 / v)
    err = wrap_pi(heading_cmd_rad - s.yaw_rad)
    rate = clamp(gain_per_s * err, -accel_limit_mps2 / v, accel_limit_mps2 / v)
    return math.atan(v * rate / G_MPS2)
