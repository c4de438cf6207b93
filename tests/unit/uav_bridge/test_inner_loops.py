"""Inner loops, envelope and outer hold loops (uav_bridge.inner_loops), without JSBSim."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest

from rdv.uav_bridge.inner_loops import (
    G_MPS2,
    Envelope,
    SurfaceGains,
    SurfaceLoopState,
    Trim,
    altitude_hold_gamma,
    apply_envelope,
    bank_limit_rad,
    course_hold_bank,
    speed_limits_mps,
    surface_autopilot_step,
    wrap_pi,
)
from rdv.uav_bridge.state import AircraftState, FlightTarget

pytestmark = pytest.mark.unit

ENV = Envelope()


def level_state(**kw: float) -> AircraftState:
    base = dict(time_s=0.0, lat_rad=0.8, lon_rad=0.1, alt_m=1000.0, v_north_mps=50.0,
                v_east_mps=0.0, v_down_mps=0.0, roll_rad=0.0, pitch_rad=0.02, yaw_rad=0.0,
                roll_rate_rps=0.0, pitch_rate_rps=0.0, yaw_rate_rps=0.0, airspeed_mps=50.0,
                eas_mps=47.6, alpha_rad=0.02, beta_rad=0.0, throttle=0.7,
                air_density_kgpm3=1.11)
    base.update(kw)
    return AircraftState(**base)


def test_wrap_pi() -> None:
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(-0.1) == pytest.approx(-0.1)


def test_bank_limit_is_45_at_cruise_and_shrinks_towards_stall() -> None:
    assert bank_limit_rad(ENV, 47.0) == pytest.approx(math.radians(45.0))
    slow = [bank_limit_rad(ENV, v) for v in (40.0, 36.0, 33.0, 31.0, 29.0)]
    assert all(a >= b for a, b in itertools.pairwise(slow))
    assert slow[2] < math.radians(40.0) and slow[3] < slow[2]
    # At the bank-margin speed (1.2 Vs) no bank is allowed.
    assert bank_limit_rad(ENV, ENV.bank_margin * ENV.stall_eas_mps) == 0.0
    # The limit keeps the stall margin: margin·Vs·√n ≤ EAS.
    for v in (32.0, 35.0, 38.0):
        phi = bank_limit_rad(ENV, v)
        n = 1.0 / math.cos(phi)
        assert ENV.bank_margin * ENV.stall_eas_mps * math.sqrt(n) <= v + 1e-9


def test_envelope_clamps_bank_speed_pitch() -> None:
    s = level_state()
    t = apply_envelope(ENV, FlightTarget(roll_rad=1.2, pitch_rad=0.9, throttle=1.7), s)
    assert t.roll_rad == pytest.approx(math.radians(45.0))
    assert t.pitch_rad == pytest.approx(ENV.pitch_max_rad)
    assert t.throttle == 1.0
    lo, hi = speed_limits_mps(ENV, s.eas_to_tas)
    assert lo == pytest.approx(ENV.speed_margin * ENV.stall_eas_mps * s.eas_to_tas)
    t = apply_envelope(ENV, FlightTarget(roll_rad=-2.0, gamma_rad=-1.0, airspeed_mps=10.0), s)
    assert t.roll_rad == pytest.approx(-math.radians(45.0))
    assert t.gamma_rad == pytest.approx(ENV.gamma_min_rad)
    assert t.airspeed_mps == pytest.approx(lo)
    t = apply_envelope(ENV, FlightTarget(roll_rad=0.0, gamma_rad=0.0, airspeed_mps=500.0), s)
    assert t.airspeed_mps == pytest.approx(hi)


def test_stall_guard_lowers_the_nose_when_slow() -> None:
    slow = level_state(airspeed_mps=30.0, eas_mps=28.5)
    t = apply_envelope(ENV, FlightTarget(roll_rad=0.3, pitch_rad=0.2, throttle=1.0), slow)
    deficit = ENV.min_eas_mps - 28.5
    assert t.pitch_rad == pytest.approx(ENV.pitch_max_rad - ENV.stall_guard_rad_per_mps
                                        * deficit)
    assert t.pitch_rad < 0.2
    assert t.roll_rad == 0.0       # 28.5 m/s EAS < 1.2 Vs: wings level only


def test_flight_target_needs_one_of_each_pair() -> None:
    with pytest.raises(ValueError):
        FlightTarget(roll_rad=0.0, pitch_rad=0.0, gamma_rad=0.0, throttle=0.5)
    with pytest.raises(ValueError):
        FlightTarget(roll_rad=0.0, pitch_rad=0.0)


def test_course_hold_turns_the_short_way() -> None:
    s = level_state()                                  # flying north
    assert course_hold_bank(math.radians(30), s) > 0   # right turn
    assert course_hold_bank(math.radians(-30), s) < 0
    s = level_state(v_north_mps=50 * math.cos(math.radians(350)),
                    v_east_mps=50 * math.sin(math.radians(350)), yaw_rad=math.radians(-10))
    assert course_hold_bank(math.radians(10), s) > 0   # 350° → 10°: right, across north
    # Feed-forward alone gives the coordinated-turn bank for that rate.
    ff = 0.1
    bank = course_hold_bank(0.0, level_state(), turn_rate_ff_rps=ff)
    assert math.tan(bank) == pytest.approx(50.0 * ff / G_MPS2)


def test_altitude_hold_climbs_when_low_and_limits_rate() -> None:
    s = level_state()
    assert altitude_hold_gamma(1010.0, s) > 0
    assert altitude_hold_gamma(990.0, s) < 0
    g = altitude_hold_gamma(5000.0, s, climb_rate_max_mps=3.0)
    assert 50.0 * math.sin(g) == pytest.approx(3.0)


def test_surface_signs() -> None:
    """Each loop pushes its surface the way JSBSim's conventions need."""
    trim = Trim()
    st = SurfaceLoopState()
    s = level_state()
    _, c = surface_autopilot_step(SurfaceGains(), ENV, trim, st, s,
                                  FlightTarget(roll_rad=0.3, pitch_rad=0.2, airspeed_mps=55.0),
                                  0.01)
    assert c.aileron > 0          # roll right
    assert c.elevator < 0         # nose up is −elevator
    assert c.throttle > trim.throttle
    _, c = surface_autopilot_step(SurfaceGains(), ENV, trim, st,
                                  level_state(yaw_rate_rps=0.2),
                                  FlightTarget(roll_rad=0.0, pitch_rad=0.02, throttle=0.5),
                                  0.01)
    assert c.rudder > 0           # too much right yaw → nose-left rudder


def test_integrators_are_bounded() -> None:
    g = SurfaceGains()
    st = SurfaceLoopState()
    s = level_state(roll_rad=-0.2, pitch_rad=-0.3, airspeed_mps=30.0, eas_mps=40.0)
    target = FlightTarget(roll_rad=0.0, pitch_rad=0.2, airspeed_mps=55.0)
    for _ in range(20_000):
        st, c = surface_autopilot_step(g, ENV, Trim(), st, s, target, 0.01)
    for v in st:
        assert abs(v) <= g.integrator_limit + 1e-12
    assert -1.0 <= c.elevator <= 1.0 and 0.0 <= c.throttle <= 1.0


def test_roll_loop_settles_on_a_simple_roll_plant() -> None:
    """p' = L_δ·δa − L_p·p, with a constant disturbing moment (the propeller's)."""
    g = SurfaceGains()
    st = SurfaceLoopState()
    phi = p = 0.0
    dt = 1.0 / 120.0
    s = level_state()
    hist = []
    for k in range(int(8.0 / dt)):
        s = replace(s, roll_rad=phi, roll_rate_rps=p)
        st, c = surface_autopilot_step(g, ENV, Trim(), st, s,
                                       FlightTarget(roll_rad=math.radians(30), gamma_rad=0.0,
                                                    airspeed_mps=50.0), dt)
        p += dt * (8.0 * c.aileron - 6.0 * p - 0.3)
        phi += dt * p
        hist.append((k * dt, phi))
    at3 = next(ph for t, ph in hist if t >= 3.0)
    assert at3 == pytest.approx(math.radians(30), abs=math.radians(2))
    assert max(ph for _, ph in hist) < math.radians(33)
    assert hist[-1][1] == pytest.approx(math.radians(30), abs=math.radians(0.3))
