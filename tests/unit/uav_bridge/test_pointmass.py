"""The eq. 58 point-mass backend and its inner loops (uav_bridge.pointmass_backend)."""

from __future__ import annotations

import math

import pytest

from rdv.math.geodesy import geodetic_to_ned
from rdv.uav_bridge.inner_loops import G_MPS2, altitude_hold_gamma
from rdv.uav_bridge.pointmass_backend import PointMassAero, PointMassBackend, isa_density_kgpm3
from rdv.uav_bridge.state import FlightTarget, InitialCondition

pytestmark = pytest.mark.unit

IC = InitialCondition(math.radians(47.0), math.radians(8.0), 1000.0, 0.0, 50.0)


def fly(b: PointMassBackend, seconds: float, target_fn):  # type: ignore[no-untyped-def]
    s = b.state
    for _ in range(round(seconds / b.dt_s)):
        s = b.step(target_fn(s))
    return s


def test_starts_trimmed_and_holds_level_flight() -> None:
    b = PointMassBackend(IC)
    s0 = b.state
    assert s0.alt_m == pytest.approx(1000.0)
    assert 0.5 < s0.throttle < 0.9
    s = fly(b, 20.0, lambda s: FlightTarget(roll_rad=0.0, gamma_rad=altitude_hold_gamma(
        1000.0, s), airspeed_mps=50.0))
    assert s.alt_m == pytest.approx(1000.0, abs=0.5)
    assert s.airspeed_mps == pytest.approx(50.0, abs=0.2)
    n, e, _ = geodetic_to_ned(s.lat_rad, s.lon_rad, s.alt_m, b.origin)
    assert n == pytest.approx(1000.0, rel=0.01)     # 20 s north at 50 m/s
    assert e == pytest.approx(0.0, abs=1.0)


def test_right_bank_turns_right_at_the_coordinated_rate() -> None:
    b = PointMassBackend(IC)
    bank = math.radians(30)
    yaws = []

    def target(s):  # type: ignore[no-untyped-def]
        yaws.append(s.yaw_rad)
        return FlightTarget(roll_rad=bank, gamma_rad=altitude_hold_gamma(1000.0, s),
                            airspeed_mps=50.0)

    s = fly(b, 10.0, target)
    assert s.roll_rad == pytest.approx(bank, abs=1e-6)
    rate = (yaws[-1] - yaws[-51]) / (50 * b.dt_s)          # last second
    assert rate == pytest.approx(G_MPS2 * math.tan(bank) / s.airspeed_mps, rel=0.03)
    assert rate > 0                                          # clockwise from above
    assert s.alt_m == pytest.approx(1000.0, abs=2.0)


def test_bank_is_rate_limited_and_enveloped() -> None:
    b = PointMassBackend(IC)
    s = b.step(FlightTarget(roll_rad=1.5, gamma_rad=0.0, airspeed_mps=50.0))
    assert s.roll_rad <= math.radians(25.0) * b.dt_s + 1e-12
    s = fly(b, 5.0, lambda s: FlightTarget(roll_rad=1.5, gamma_rad=0.0, airspeed_mps=50.0))
    assert s.roll_rad == pytest.approx(math.radians(45.0), abs=1e-3)
    assert s.roll_rad <= math.radians(45.0)


def test_heading_east_moves_east() -> None:
    b = PointMassBackend(InitialCondition(IC.lat_rad, IC.lon_rad, 800.0, math.pi / 2, 45.0))
    s = fly(b, 10.0, lambda s: FlightTarget(roll_rad=0.0, gamma_rad=0.0, airspeed_mps=45.0))
    n, e, _d = geodetic_to_ned(s.lat_rad, s.lon_rad, s.alt_m, b.origin)
    assert e == pytest.approx(450.0, rel=0.01) and abs(n) < 1.0
    assert s.v_east_mps == pytest.approx(45.0, abs=0.1)


def test_speed_and_flight_path_targets_are_followed() -> None:
    b = PointMassBackend(IC)
    s = fly(b, 30.0, lambda s: FlightTarget(roll_rad=0.0, gamma_rad=math.radians(3),
                                            airspeed_mps=45.0))
    assert s.airspeed_mps == pytest.approx(45.0, abs=0.3)
    assert s.flight_path_rad == pytest.approx(math.radians(3), abs=math.radians(0.2))
    assert s.alt_m > 1050.0


def test_open_loop_throttle_and_pitch() -> None:
    b = PointMassBackend(IC)
    s = fly(b, 5.0, lambda s: FlightTarget(roll_rad=0.0, pitch_rad=math.radians(5),
                                           throttle=1.0))
    assert s.throttle == 1.0
    assert s.pitch_rad == pytest.approx(math.radians(5), abs=math.radians(0.5))
    assert s.climb_rate_mps > 0.5


def test_aero_model_is_c172_like() -> None:
    aero = PointMassAero()
    rho = isa_density_kgpm3(1000.0)
    assert rho == pytest.approx(1.112, abs=0.002)
    lift = aero.mass_kg * G_MPS2
    drag = aero.drag_n(50.0, rho, lift)
    assert 0.5 < drag / aero.thrust_n(1.0, 50.0, rho) < 0.9   # cruise at ~70 % throttle
