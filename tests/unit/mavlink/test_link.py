"""The companion link (rdv.mavlink.link): telemetry → SI, and the setpoint stream schedule.

A stand-in vehicle endpoint on loopback feeds the link real MAVLink packets.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import pytest

from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned
from rdv.mavlink import wire
from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink

pytestmark = [pytest.mark.unit, pytest.mark.timeout(20)]

ORIGIN = GeodeticPoint.from_degrees(47.0, 8.0, 400.0)


@pytest.fixture
def rig() -> Iterator[tuple[VehicleLink, MavEndpoint]]:
    link = VehicleLink("udpin:127.0.0.1:0", origin=ORIGIN)
    port = link.endpoint.local_address[1]
    fake = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=9, source_component=1)
    yield link, fake
    link.close()
    fake.close()


def pump(link: VehicleLink, until: Any, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not until() and time.monotonic() < deadline:
        link.poll(0.02)
    assert until()


def heartbeat(fake: MavEndpoint, mode: int = 15, armed: bool = True, state: int = 4) -> Any:
    base = 1 | (128 if armed else 0)
    return fake.mav.heartbeat_encode(1, 3, base, mode, state, 3)


def test_telemetry_is_converted_to_si(rig: tuple[VehicleLink, MavEndpoint]) -> None:
    link, fake = rig
    fake.send(heartbeat(fake))
    pump(link, lambda: link.target_system == 9)
    lat, lon, alt = math.radians(47.01), math.radians(8.02), 1234.5
    fake.send(fake.mav.global_position_int_encode(
        12_340, wire.deg_e7(lat), wire.deg_e7(lon), wire.mm_int32(alt), 0, 1234, -567, 89, 9000))
    fake.send(fake.mav.attitude_encode(12_350, 0.3, -0.1, 1.5, 0.01, 0.02, 0.03))
    fake.send(fake.mav.vfr_hud_encode(47.5, 50.1, 86, 73, alt, 0.4))
    fake.send(heartbeat(fake, state=mv.MAV_STATE_CRITICAL))
    fake.send(fake.mav.statustext_encode(2, b"Failsafe: test"))
    pump(link, lambda: link.telemetry.airspeed_mps is not None
         and link.telemetry.failsafe is not None and len(link.statustexts) == 1)
    t = link.telemetry
    assert t.armed and t.mode == 15 and t.mode_name == "GUIDED"
    assert t.lat_rad == pytest.approx(lat, abs=1e-9) and t.alt_m == pytest.approx(alt)
    n, e, d = geodetic_to_ned(lat, lon, alt, ORIGIN)
    assert (t.north_m, t.east_m, t.down_m) == pytest.approx((n, e, d), abs=0.02)
    assert t.position_enu_m == pytest.approx((e, n, -d), abs=0.02)
    assert (t.v_north_mps, t.v_east_mps, t.v_down_mps) == pytest.approx((12.34, -5.67, 0.89))
    assert t.velocity_enu_mps == pytest.approx((-5.67, 12.34, -0.89))
    assert (t.roll_rad, t.pitch_rad, t.yaw_rad) == pytest.approx((0.3, -0.1, 1.5))
    assert t.vehicle_time_s == pytest.approx(12.35)
    assert t.throttle == pytest.approx(0.73) and t.airspeed_mps == pytest.approx(47.5)
    assert t.failsafe is True                      # HEARTBEAT MAV_STATE_CRITICAL
    assert (t.autopilot, t.vehicle_type) == (mv.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mv.MAV_TYPE_FIXED_WING)
    assert link.statustexts[0] == (2, "Failsafe: test")


def test_other_systems_are_ignored(rig: tuple[VehicleLink, MavEndpoint]) -> None:
    link, fake = rig
    fake.send(heartbeat(fake))
    pump(link, lambda: link.target_system == 9)
    other = MavEndpoint(f"udpout:127.0.0.1:{link.endpoint.local_address[1]}",
                        source_system=10, source_component=1)
    try:
        other.send(other.mav.attitude_encode(1, 1.0, 1.0, 1.0, 0, 0, 0))
        fake.send(fake.mav.attitude_encode(2, 0.1, 0.2, 0.3, 0, 0, 0))
        pump(link, lambda: link.telemetry.roll_rad is not None)
        link.poll(0.05)
        assert link.telemetry.roll_rad == pytest.approx(0.1)
    finally:
        other.close()


def test_setpoints_stream_on_the_vehicle_clock(rig: tuple[VehicleLink, MavEndpoint]) -> None:
    link, fake = rig
    fake.send(heartbeat(fake))
    pump(link, lambda: link.target_system == 9)
    link.set_attitude(0.5, 0.05, throttle=None)     # sends one right away
    assert link.setpoints_sent == 1
    # Vehicle time advances 1 s in 100 ms steps: 20 Hz → one per step here, and the
    # heartbeat once a second.
    for k in range(1, 11):
        fake.send(fake.mav.attitude_encode(100 * k, 0, 0, 0, 0, 0, 0))
        pump(link, lambda k=k: link.telemetry.vehicle_time_s == pytest.approx(0.1 * k))
        link.tick()
    assert link.setpoints_sent == 11
    got: list[Any] = []
    deadline = time.monotonic() + 2.0
    while len([m for m in got if m.get_type() == "SET_ATTITUDE_TARGET"]) < 11 and \
            time.monotonic() < deadline:
        got += fake.recv(0.05)
    sp = [m for m in got if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert len(sp) == 11
    roll, pitch, _ = wire.euler_from_quaternion(*sp[-1].q)
    assert (roll, pitch) == pytest.approx((0.5, 0.05))
    # ArduPlane's reading: attitude ignored, the roll- and pitch-rate bits clear select
    # roll and pitch, yaw not selected, throttle ignored.
    assert sp[-1].type_mask == 0x80 | 0x04 | 0x40 and sp[-1].target_system == 9
    hbs = [m for m in got if m.get_type() == "HEARTBEAT"]
    assert 1 <= len(hbs) <= 3
    assert hbs[0].type == mv.MAV_TYPE_ONBOARD_CONTROLLER
    link.stop_setpoints()
    link.tick(5.0)
    assert link.setpoints_sent == 11
    link.reposition(math.radians(47.1), math.radians(8.2), 950.0, radius_m=441.0, ccw=True,
                    change_mode=True)
    got = []
    while not got:
        got = [m for m in fake.recv(0.05) if m.get_type() == "COMMAND_INT"]
    c = got[0]
    assert (c.command, c.frame, c.param2, c.param3, c.param4) == (
        mv.MAV_CMD_DO_REPOSITION, mv.MAV_FRAME_GLOBAL, 1.0, 441.0, 1.0)
    assert (c.x, c.y, c.z) == (471000000, 82000000, 950.0) and c.param1 == 0.0
    fake.send(fake.mav.command_ack_encode(mv.MAV_CMD_DO_REPOSITION, 0, 0, 0, 255, 191))
    pump(link, lambda: link.ack_counts[(mv.MAV_CMD_DO_REPOSITION, 0)] == 1)
    assert link.commands_sent[mv.MAV_CMD_DO_REPOSITION] == 1


def test_commands_need_a_vehicle() -> None:
    link = VehicleLink("udpin:127.0.0.1:0")
    try:
        with pytest.raises(RuntimeError):
            link.arm()
        with pytest.raises(TimeoutError):
            link.wait_heartbeat(0.2)
    finally:
        link.close()
    with pytest.raises(ValueError):
        VehicleLink("udpin:127.0.0.1:0", setpoint_rate_hz=5.0)
