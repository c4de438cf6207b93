"""Flying a real bridge through the companion link: bank on command, fail safe, resume.

The bridge listens (``udpin``) and the companion reaches it (``udpout``), the other way
round from the ground-station test. JSBSim runs at 10× real time; the companion streams
on the vehicle's clock, so its 20 Hz holds in sim time.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from uav_support import bridge, free_udp_port

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]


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


@pytest.mark.parametrize("backend", ["jsbsim", "pointmass"])
def test_bank_failsafe_resume(tmp_path: Path, backend: str) -> None:
    port = free_udp_port()
    origin = GeodeticPoint.from_degrees(-35.36, 149.16, 0.0)
    with bridge(tmp_path, "--mavlink", f"udpin:127.0.0.1:{port}", "--speed", "10",
                "--backend", backend, "--lat", "-35.36", "--lon", "149.16", "--alt-m", "1200",
                "--heading-deg", "0", "--airspeed-mps", "50", sysid=5) as b:
        link = VehicleLink(f"udpout:127.0.0.1:{port}", origin=origin)
        try:
            assert link.wait_heartbeat(20) == 5
            assert link.set_message_interval("ATTITUDE", 20) == mv.MAV_RESULT_ACCEPTED
            assert link.arm() == mv.MAV_RESULT_ACCEPTED
            assert link.set_mode("GUIDED") == mv.MAV_RESULT_ACCEPTED
            assert link.wait_for(lambda t: t.mode_name == "GUIDED", 5.0)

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

            # --- setpoints stop: > 1 s later the vehicle fails safe, wings level
            link.stop_setpoints()
            t_stop = link.telemetry.vehicle_time_s
            took = run_until(link, lambda t: bool(t.failsafe), 5.0)
            assert took is not None, "no failsafe reported"
            # The last setpoint left at most one period (0.05 s) before t_stop, and
            # SYS_STATUS comes at 10 Hz: failsafe is seen 0.95 .. 1.15 s (+ slack) later.
            assert 0.9 <= took <= 1.6, took
            assert link.telemetry.system_status == mv.MAV_STATE_CRITICAL or link.wait_for(
                lambda t: t.system_status == mv.MAV_STATE_CRITICAL, 2.0)
            assert any(text.startswith("Failsafe") for _, text in link.statustexts)
            alt_fs = link.telemetry.alt_m
            took = run_until(link, lambda t: abs(deg(t.roll_rad)) < 3.0, 8.0)
            assert took is not None, "wings did not level"
            held = hold_for(link, 8.0)
            assert max(abs(deg(s.roll_rad)) for s in held) < 3.0
            assert all(abs(s.alt_m - alt_fs) < 30.0 for s in held)
            assert all(s.failsafe for s in held[5:])
            assert link.telemetry.vehicle_time_s - t_stop > 9.0

            # --- setpoints return (velocity this time: due west, level): resume
            link.set_velocity_ned(0.0, -48.0, 0.0)
            took = run_until(link, lambda t: t.failsafe is False, 3.0)
            assert took is not None, "failsafe not cleared"
            assert any("cleared" in text for _, text in link.statustexts)
            took = run_until(link, lambda t: abs(((deg(t.yaw_rad) + 360) % 360) - 270) < 5,
                             30.0)
            assert took is not None, "did not turn onto the commanded course"
            assert link.telemetry.v_east_mps < -40.0
            assert b.alive()
        finally:
            link.close()
        code, err, stats = b.stop()
    assert code == 0, err
    assert stats is not None
    assert stats["vehicle"]["failsafe_entries"] == 1
    assert stats["vehicle"]["setpoints_rejected"] == 0
    assert stats["vehicle"]["handler_errors"] == 0
