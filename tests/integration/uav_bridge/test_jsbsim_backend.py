"""The JSBSim backend in-process (real JSBSim, no MAVLink): air start, trim, inner loops."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned
from rdv.uav_bridge.inner_loops import altitude_hold_gamma
from rdv.uav_bridge.jsbsim_backend import JSBSimBackend, available_aircraft
from rdv.uav_bridge.state import BackendError, FlightTarget, InitialCondition

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

IC = InitialCondition(math.radians(47.4), math.radians(8.5), 1200.0, math.radians(90), 50.0)


def fly(b: JSBSimBackend, seconds: float, target_fn):  # type: ignore[no-untyped-def]
    out = []
    for _ in range(round(seconds / b.dt_s)):
        out.append(b.step(target_fn(b.state)))
    return out


def test_air_start_is_trimmed_with_the_engine_running(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    b = JSBSimBackend("c172x", IC)
    assert b.engine_running and b.dt_s == pytest.approx(1 / 120)
    s0 = b.state
    assert s0.alt_m == pytest.approx(1200.0, abs=1.0)
    assert s0.airspeed_mps == pytest.approx(50.0, abs=0.1)
    assert math.degrees(s0.yaw_rad) == pytest.approx(90.0, abs=0.1)
    # Hands off (wings level, hold altitude and speed) for 20 s: it stays put.
    hist = fly(b, 20.0, lambda s: FlightTarget(
        roll_rad=0.0, gamma_rad=altitude_hold_gamma(1200.0, s), airspeed_mps=50.0))
    assert max(abs(s.alt_m - 1200.0) for s in hist) < 3.0
    assert max(abs(s.airspeed_mps - 50.0) for s in hist) < 1.0
    assert max(abs(math.degrees(s.roll_rad)) for s in hist) < 1.0
    n, e, _ = geodetic_to_ned(hist[-1].lat_rad, hist[-1].lon_rad, hist[-1].alt_m,
                              GeodeticPoint(IC.lat_rad, IC.lon_rad, 0.0))
    assert e == pytest.approx(1000.0, rel=0.02) and abs(n) < 15.0   # 20 s east at 50 m/s
    assert not list(tmp_path.iterdir())                            # no JSBSim CSV output


def test_coordinated_turn_and_bank_limit() -> None:
    b = JSBSimBackend("c172x", IC)
    hist = fly(b, 12.0, lambda s: FlightTarget(
        roll_rad=math.radians(30), gamma_rad=altitude_hold_gamma(1200.0, s),
        airspeed_mps=50.0))
    t_reach = next(i * b.dt_s for i, s in enumerate(hist)
                   if abs(math.degrees(s.roll_rad) - 30) < 2)
    assert t_reach < 3.0
    late = hist[len(hist) // 2:]
    assert all(abs(math.degrees(s.roll_rad) - 30) < 1.5 for s in late)
    assert max(abs(math.degrees(s.beta_rad)) for s in late) < 1.0      # coordinated
    assert max(abs(s.alt_m - 1200.0) for s in hist) < 10.0
    s = late[-1]
    # Turn rate of a coordinated turn: ψ̇ = g tan φ / V (heading from successive states).
    rate = (late[-1].yaw_rad - late[-121].yaw_rad) / (120 * b.dt_s)
    assert rate == pytest.approx(9.80665 * math.tan(s.roll_rad) / s.airspeed_mps, rel=0.05)
    hist = fly(b, 8.0, lambda s: FlightTarget(roll_rad=math.radians(80), pitch_rad=0.05,
                                              airspeed_mps=50.0))
    assert max(math.degrees(s.roll_rad) for s in hist) < 46.0


def test_slow_flight_keeps_the_stall_margin() -> None:
    b = JSBSimBackend("c172x", IC)
    # Nose high at idle: the stall guard lowers the nose before the stall.
    hist = fly(b, 40.0, lambda s: FlightTarget(roll_rad=math.radians(40),
                                               pitch_rad=math.radians(15), throttle=0.0))
    assert min(s.eas_mps for s in hist) > 24.7 * 1.05
    assert max(math.degrees(s.alpha_rad) for s in hist) < 15.0


CUB_IC = InitialCondition(math.radians(47.4), math.radians(8.5), 600.0, math.radians(90), 22.0)


def test_j3cub_flies_the_sitl_planes_speeds_inside_its_envelope() -> None:
    """The small airframe at the SITL plane's 22 m/s: level, a 30° loiter turn (the
    scenario's R = v²/(g tan 30°)), a climb with a faster airspeed, and the envelope
    holding the bank, the slowest airspeed and the altitude when asked for more."""
    b = JSBSimBackend("J3Cub", CUB_IC)
    env = b.envelope
    assert env.min_eas_mps == pytest.approx(20.8) and env.max_eas_mps == 32.0
    hold = 600.0

    def level(roll: float, v: float, alt: float = hold):  # type: ignore[no-untyped-def]
        return lambda s: FlightTarget(roll_rad=roll, gamma_rad=altitude_hold_gamma(alt, s),
                                      airspeed_mps=v)

    hist = fly(b, 20.0, level(0.0, 22.0))
    assert max(abs(s.alt_m - hold) for s in hist) < 1.0
    assert max(abs(s.airspeed_mps - 22.0) for s in hist) < 0.5
    hist = fly(b, 20.0, level(math.radians(30), 22.0))
    late = hist[len(hist) // 2:]
    assert all(abs(math.degrees(s.roll_rad) - 30.0) < 2.0 for s in late)
    assert max(abs(math.degrees(s.beta_rad)) for s in late) < 1.5        # coordinated
    assert max(abs(s.alt_m - hold) for s in hist) < 3.0

    def stall_margin(states) -> float:  # type: ignore[no-untyped-def]
        """The smallest EAS / stall speed at the load factor of the bank, Vs·√(1/cos φ)."""
        return min(s.eas_mps / (env.stall_eas_mps / math.sqrt(math.cos(s.roll_rad)))
                   for s in states)

    assert stall_margin(hist) > 1.15
    rate = (late[-1].yaw_rad - late[-121].yaw_rad) / (120 * b.dt_s)
    radius = late[-1].groundspeed_mps / rate
    assert radius == pytest.approx(22.0 ** 2 / (9.80665 * math.tan(math.radians(30))),
                                   rel=0.1)
    hist = fly(b, 30.0, level(0.0, 26.0, hold + 50.0))                   # climb, faster
    assert hist[-1].alt_m == pytest.approx(hold + 50.0, abs=6.0)
    assert stall_margin(hist) > 1.15
    assert hist[-1].airspeed_mps == pytest.approx(26.0, abs=1.0)
    hist = fly(b, 30.0, level(math.radians(-60), 15.0, hold + 50.0))     # too steep, too slow
    assert min(math.degrees(s.roll_rad) for s in hist) > -37.0        # 35°, 2° of overshoot
    assert stall_margin(hist) > 1.05
    assert max(abs(s.alt_m - hold - 50.0) for s in hist) < 10.0


def test_refusals(capfd: pytest.CaptureFixture[str]) -> None:
    assert "c172x" in available_aircraft() and "f16" in available_aircraft()
    with pytest.raises(BackendError):
        JSBSimBackend("f16", IC)                      # no tuned inner loops
    with pytest.raises(BackendError) as err:
        JSBSimBackend("c172x", InitialCondition(0.0, 0.0, 3500.0, 0.0, 70.0))
    assert err.value.field == "--airspeed-mps"
    out, _ = capfd.readouterr()
    assert "trimmable" not in out                    # JSBSim's trim chatter is silenced
    print("stdout works")                            # ... and fd 1 was restored
    assert capfd.readouterr().out == "stdout works\n"
