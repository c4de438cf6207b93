"""What the companion link reads of a real autopilot beyond position and attitude
(rdv.mavlink.telemetry through rdv.mavlink.link): the 0/0 fix sent before a position, GPS,
EKF, origin, home, landed state, pre-arm bits, parameters, and TIMESYNC.

A stand-in vehicle endpoint on loopback feeds the link real MAVLink packets.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import VehicleLink

pytestmark = [pytest.mark.unit, pytest.mark.timeout(20)]

HOME = GeodeticPoint.from_degrees(47.397742, 8.545594, 488.0)


@pytest.fixture
def rig() -> Iterator[tuple[VehicleLink, MavEndpoint]]:
    link = VehicleLink("udpin:127.0.0.1:0")           # no origin: the first real fix
    port = link.endpoint.local_address[1]
    fake = MavEndpoint(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    fake.send(fake.mav.heartbeat_encode(1, 3, 1, 0, 3, 3))
    pump(link, lambda: link.target_system == 1)
    yield link, fake
    link.close()
    fake.close()


def pump(link: VehicleLink, until: Any, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not until() and time.monotonic() < deadline:
        link.poll(0.02)
    assert until()


def gpi(fake: MavEndpoint, t_ms: int, lat_e7: int, lon_e7: int, alt_mm: int, rel_mm: int
        ) -> Any:
    return fake.mav.global_position_int_encode(t_ms, lat_e7, lon_e7, alt_mm, rel_mm, 0, 0, 0,
                                               9000)


def test_the_fix_sent_before_a_position_is_no_position(rig):
    link, fake = rig
    fake.send(gpi(fake, 2045, 0, 0, -50, -56))            # ArduPlane SITL at boot
    pump(link, lambda: link.telemetry.position_time_s is not None)
    t = link.telemetry
    assert not t.position_valid and link.origin is None and t.position_enu_m is None
    lat, lon = wire.deg_e7(HOME.lat_rad), wire.deg_e7(HOME.lon_rad)
    fake.send(gpi(fake, 21064, lat, lon, 488_410, 315))
    pump(link, lambda: link.telemetry.position_valid)
    assert link.origin is not None                         # taken from the real fix
    assert math.degrees(link.origin.lat_rad) == pytest.approx(47.397742, abs=1e-7)
    assert t.relative_alt_m == pytest.approx(0.315) and t.position_time_s == 21.064
    assert t.position_enu_m == pytest.approx((0.0, 0.0, 488.41), abs=0.01)


def test_gps_ekf_origin_home_landed_state_sensors_and_parameters(rig):
    link, fake = rig
    lat, lon = wire.deg_e7(HOME.lat_rad), wire.deg_e7(HOME.lon_rad)
    m = fake.mav
    fake.send(m.gps_raw_int_encode(0, 6, lat, lon, 488_000, 80, 120, 0, 0, 10))
    fake.send(m.ekf_status_report_encode(0x33F, 0.0, 0.0, 0.0, 0.0, 0.0))
    fake.send(m.gps_global_origin_encode(0, 0, 0))        # 0/0: not an origin
    fake.send(m.home_position_encode(lat, lon, 488_100, 0.0, 0.0, 0.0,
                                     (math.nan,) * 4, 0.0, 0.0, 0.0))
    fake.send(m.extended_sys_state_encode(0, mv.MAV_LANDED_STATE_ON_GROUND))
    pre = mv.MAV_SYS_STATUS_PREARM_CHECK
    fake.send(m.sys_status_encode(pre | 1, pre | 1, 1, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0))
    fake.send(m.param_value_encode(b"AIRSPEED_MIN", 10.0, mv.MAV_PARAM_TYPE_INT16, 900, 1))
    t = link.telemetry
    pump(link, lambda: "AIRSPEED_MIN" in t.params)
    assert (t.gps_fix_type, t.gps_satellites, t.ekf_flags) == (6, 10, 0x33F)
    assert t.ekf_origin is None
    assert t.home is not None and t.home.alt_m == pytest.approx(488.1)
    assert t.landed_state == mv.MAV_LANDED_STATE_ON_GROUND
    assert t.sensors_present & pre and not t.sensors_health & pre
    assert t.params == {"AIRSPEED_MIN": 10.0}
    fake.send(m.gps_global_origin_encode(lat, lon, 488_100))
    pump(link, lambda: t.ekf_origin is not None)


def test_timesync_answers_map_the_vehicle_clock_and_its_own_requests_do_not(rig):
    link, fake = rig
    fake.send(fake.mav.timesync_encode(0, 10_004_330_001))   # ArduPilot's own request
    assert link.sync_clock()                                  # ours
    got: list[Any] = []
    deadline = time.monotonic() + 2.0
    while not got and time.monotonic() < deadline:
        got = [x for x in fake.recv(0.05) if x.get_type() == "TIMESYNC"]
    assert got and got[0].tc1 == 0
    fake.send(fake.mav.timesync_encode(30_681_000_000, got[0].ts1))   # 30.681 s since boot
    pump(link, lambda: link.clock.synced)
    assert link.clock.answers == 1 and len(link.clock.samples) == 1
    assert link.clock.vehicle_now(link.clock.samples[0].wall_s) == pytest.approx(30.681)


def test_a_parameter_is_set_when_the_vehicle_echoes_it(rig):
    link, fake = rig
    stop = threading.Event()

    def vehicle() -> None:          # echo each PARAM_SET as ArduPilot does
        while not stop.is_set():
            for x in fake.recv(0.02):
                if x.get_type() == "PARAM_SET":
                    fake.send(fake.mav.param_value_encode(x.param_id.encode(), x.param_value,
                                                          x.param_type, 900, 1))
    th = threading.Thread(target=vehicle, daemon=True)
    th.start()
    try:
        assert link.set_param("TKOFF_ALT", 60.0)
        assert link.telemetry.params["TKOFF_ALT"] == 60.0
    finally:
        stop.set()
        th.join(timeout=2)
