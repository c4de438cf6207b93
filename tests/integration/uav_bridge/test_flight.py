"""Flying a real bridge (ArduPlane personality) through the companion link, both flight
models: bank on command, ArduPlane's 3 s attitude timeout, then a guided reposition flown
to and loitered.

The bridge listens (``udpin``) and the companion reaches it (``udpout``), the other way
round from the ground-station test. The companion streams on the vehicle's clock, so its
20 Hz holds in sim time, as long as this process gets the CPU when it is due: ArduPlane
drops an attitude target after 3 s of sim time without one, which is 0.3 s of wall time
at 10× real time, less than a loaded 2-core machine can promise a test process. So the
attitude part runs at 2× (1.5 s of wall time of slack), and the long reposition, which
needs no stream, at 10×.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import pytest
from uav_support import bridge, free_udp_port

from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]


def deg(x: float | None) -> float:
    assert x is not None
    return math.degrees(x)


def run_until(link: VehicleLink, pred, sim_s: float):  # type: ignore[no-untyped-def]
    """Wait until ``pred(telemetry)``; returns the vehicle (sim) time it took, or None."""
    t0 = link.telemetry.vehicle_time_s
    assert t0 is not None
    ok = link.wait_for(lambda t: pred(t) or (t.vehicle_time_s or 0) - t0 > sim_s, 30.0)
    assert ok, "the bridge stopped sending telemetry"
    t = link.telemetry
    return (t.vehicle_time_s - t0) if pred(t) else None


def hold_for(link: VehicleLink, sim_s: float):  # type: ignore[no-untyped-def]
    """Sample telemetry for ``sim_s`` of sim time; returns the list of snapshots."""
    t0 = link.telemetry.vehicle_time_s
    samples = []
    link.wait_for(lambda t: samples.append(link.snapshot()) is not None
                  or (t.vehicle_time_s or 0) - t0 >= sim_s, 30.0)
    return samples


ORIGIN = GeodeticPoint.from_degrees(-35.36, 149.16, 0.0)


@contextlib.contextmanager
def guided_flight(tmp_path: Path, backend: str, speed: float):  # type: ignore[no-untyped-def]
    """A bridge at ``speed``× real time, armed and in GUIDED through a companion link;
    yields (bridge, link). At exit: the bridge stopped cleanly, an ArduPlane that never
    failed safe, ignored nothing the companion sent and raised in no handler."""
    port = free_udp_port()
    with bridge(tmp_path, "--mavlink", f"udpin:127.0.0.1:{port}", "--speed", repr(speed),
                "--backend", backend, "--lat", "-35.36", "--lon", "149.16", "--alt-m", "1200",
                "--heading-deg", "0", "--airspeed-mps", "50", sysid=5) as b:
        link = VehicleLink(f"udpout:127.0.0.1:{port}", origin=ORIGIN)
        try:
            assert link.wait_heartbeat(20) == 5
            assert link.set_message_interval("ATTITUDE", 20) == mv.MAV_RESULT_ACCEPTED
            assert link.arm() == mv.MAV_RESULT_ACCEPTED
            assert link.set_mode("GUIDED") == mv.MAV_RESULT_ACCEPTED
            assert link.wait_for(lambda t: t.mode_name == "GUIDED", 5.0)
            yield b, link
            assert b.alive()
        finally:
            link.close()
        code, err, stats = b.stop()
    assert code == 0, err
    assert stats is not None and stats["autopilot"] == "arduplane"
    assert stats["vehicle"]["failsafe_entries"] == 0
    assert stats["vehicle"]["ignored_total"] == 0, stats["vehicle"]["ignored"]
    assert stats["vehicle"]["handler_errors"] == 0


@pytest.mark.parametrize("backend", ["jsbsim", "pointmass"])
def test_bank_failsafe_resume(tmp_path: Path, backend: str) -> None:
    with guided_flight(tmp_path, backend, 2.0) as (_, link):
        # --- attitude setpoint: bank 30° right within a few seconds, and hold it
        link.set_attitude(math.radians(30), math.radians(3))
        took = run_until(link, lambda t: abs(deg(t.roll_rad) - 30) < 2.0, 8.0)
        assert took is not None and took < 4.0, f"bank not reached ({took})"
        held = hold_for(link, 4.0)
        rolls = [deg(s.roll_rad) for s in held]
        assert min(rolls) > 27.0 and max(rolls) < 33.0, (min(rolls), max(rolls))
        assert max(deg(abs(s.roll_rad)) for s in held) <= 45.5
        yaw_rate = [s.yaw_rate_rps for s in held]
        assert sum(yaw_rate) / len(yaw_rate) > 0.05        # turning right
        assert not link.telemetry.failsafe
        # --- over-bank request: the envelope caps it at 45°
        link.set_attitude(math.radians(70), math.radians(3))
        held = hold_for(link, 6.0)
        assert max(deg(s.roll_rad) for s in held) <= 46.0
        assert deg(held[-1].roll_rad) == pytest.approx(45.0, abs=2.0)

        # --- set-points stop: 3 s later ArduPlane quietly loiters the guided point
        # again (clockwise: a right bank), no failsafe, no mode change
        link.set_attitude(math.radians(-20))
        assert run_until(link, lambda t: deg(t.roll_rad) < -15.0, 6.0) is not None
        link.stop_setpoints()
        took = run_until(link, lambda t: deg(t.roll_rad) > 0.0, 10.0)
        assert took is not None and 2.8 <= took <= 5.0, took
        assert link.telemetry.mode_name == "GUIDED" and not link.telemetry.failsafe


@pytest.mark.parametrize("backend", ["jsbsim", "pointmass"])
def test_reposition_flown_and_loitered(tmp_path: Path, backend: str) -> None:
    with guided_flight(tmp_path, backend, 10.0) as (_, link):
        # --- a reposition 2 km west: flown to and loitered counter-clockwise at 441 m
        lat, lon = math.radians(-35.36), math.radians(149.16 - 2000.0 / 90_800.0)
        link.reposition(lat, lon, 1200.0, radius_m=441.0, ccw=True, change_mode=False)
        assert link.wait_for(lambda t: link.ack_counts[(mv.MAV_CMD_DO_REPOSITION,
                                                        mv.MAV_RESULT_ACCEPTED)] == 1, 5.0)

        def distance(t) -> float:  # type: ignore[no-untyped-def]
            return math.hypot(*geodetic_to_ned(t.lat_rad, t.lon_rad, 0.0,
                                               GeodeticPoint(lat, lon, 0.0))[:2])
        assert run_until(link, lambda t: distance(t) < 500.0, 200.0) is not None
        held = hold_for(link, 60.0)
        assert all(380.0 < distance(x) < 500.0 for x in held[-300:]), \
            [round(distance(x)) for x in held[-300::30]]
        assert deg(held[-1].roll_rad) < -15.0                 # counter-clockwise
