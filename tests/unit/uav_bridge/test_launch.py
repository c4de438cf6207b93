"""A ground start (uav_bridge.launch) and ArduPlane's take-off in TAKEOFF mode on it.

In-process: the point-mass J3 Cub behind the runway, the ArduPlane personality, real
pymavlink messages. What the real ArduPlane 4.6.2 says during the same take-off is in
tests/data/sitl/arduplane-4.6.2.json ("takeoff"), checked by tests/integration/parity.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.arduplane import ArduPlane
from rdv.uav_bridge.launch import GroundStart
from rdv.uav_bridge.navigation import flat_ne_m
from rdv.uav_bridge.pointmass_backend import DT_S, PRESETS, PointMassBackend
from rdv.uav_bridge.state import FlightTarget, InitialCondition
from rdv.uav_bridge.vehicle import VehicleConfig

pytestmark = pytest.mark.unit

SYSID, GROUND_M = 3, 488.0
IC = InitialCondition(math.radians(47.4), math.radians(8.5), GROUND_M, math.radians(90), 23.0)
AERO, ENV = PRESETS["J3Cub"]


class _Null:
    def write(self, data: bytes) -> None:
        pass


GCS = mv.MAVLink(_Null(), 255, 190)
DECODER = mv.MAVLink(_Null(), 0, 0)


def runway() -> GroundStart:
    return GroundStart(lambda ic: PointMassBackend(ic, aero=AERO, envelope=ENV), IC, ENV, DT_S)


def test_it_stands_until_the_throttle_opens_then_rolls_and_lifts_off() -> None:
    b = runway()
    for _ in range(100):
        s = b.step(FlightTarget(roll_rad=0.0, gamma_rad=0.0, throttle=0.0))
    assert s.on_ground and s.groundspeed_mps == 0.0 and s.alt_m == pytest.approx(GROUND_M)
    steps = 0
    while b.state.on_ground and steps < 3000:
        b.step(FlightTarget(roll_rad=0.0, gamma_rad=0.0, throttle=1.0))
        steps += 1
    s = b.state
    assert not s.on_ground and b.model is not None
    assert s.airspeed_mps == pytest.approx(b.rotate_speed_mps, abs=0.2)
    assert s.alt_m == pytest.approx(GROUND_M + 2.0, abs=0.1)
    assert math.degrees(s.yaw_rad) == pytest.approx(90.0, abs=0.1)   # along its heading
    # v² = 2·a·d less the rolling drag: the roll is about 100 m for a Cub
    n, e = flat_ne_m(s.lat_rad, s.lon_rad, IC.lat_rad, IC.lon_rad)
    assert 80.0 < e < 130.0 and abs(n) < 1.0


def texts(out: list[Any]) -> list[str]:
    return [m.text for m in out if m.get_type() == "STATUSTEXT"]


def test_arduplane_on_the_ground_then_takeoff_mode_climbs_and_loiters() -> None:
    b = runway()
    cfg = VehicleConfig(SYSID, GeodeticPoint(IC.lat_rad, IC.lon_rad, GROUND_M), 23.0,
                        min_interval_s=DT_S, params=(("TKOFF_ALT", 40.0),))
    v = ArduPlane(cfg, mv.MAVLink(_Null(), SYSID, 1), b.envelope, b.state)
    start = [m.get_type() for m in v.replies()]
    assert start == ["GPS_GLOBAL_ORIGIN", "HOME_POSITION"]       # sent when they are set
    hb = v.heartbeat()
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (0, 81, mv.MAV_STATE_STANDBY)
    assert v.home().alt_m == pytest.approx(GROUND_M)              # home: where it stands

    def send(msg: Any) -> list[Any]:
        v.handle(DECODER.parse_buffer(msg.pack(GCS))[0], t, b.state)
        return v.replies()

    t = 0.0
    send(GCS.command_long_encode(SYSID, 1, mv.MAV_CMD_DO_SET_MODE, 0, 1, 13, 0, 0, 0, 0, 0))
    send(GCS.param_set_encode(SYSID, 1, b"ARMING_CHECK", 0, mv.MAV_PARAM_TYPE_INT32))
    said = texts(send(GCS.command_long_encode(SYSID, 1, mv.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                                              0, 0, 0, 0, 0, 0)))
    assert said == ["Warning: Arming Checks Disabled", "Throttle armed"]
    assert v.heartbeat().base_mode == 217 and v.heartbeat().system_status == 3  # still ground
    landed = set()
    while t < 200.0:
        s = b.step(v.control_target(t, b.state))
        t += DT_S
        out = v.outgoing(t, s)
        said += texts(out)
        landed |= {m.landed_state for m in out if m.get_type() == "EXTENDED_SYS_STATE"}
        landed.add(v.encoders[mv.MAVLINK_MSG_ID_EXTENDED_SYS_STATE](t, s).landed_state)
    assert said[2].startswith("Armed AUTO, xaccel = 0.0 m/s/s, waiting 0.2 sec")
    assert said[3].startswith("Triggered AUTO. GPS speed = ")
    assert said[4].startswith("Takeoff to 40m for 200.0m heading 90.0 deg")
    assert landed >= {mv.MAV_LANDED_STATE_ON_GROUND, mv.MAV_LANDED_STATE_TAKEOFF,
                      mv.MAV_LANDED_STATE_IN_AIR}
    s = b.state
    assert v.mode == 13 and v.heartbeat().system_status == mv.MAV_STATE_ACTIVE
    assert s.alt_m - GROUND_M == pytest.approx(40.0, abs=5.0)    # at TKOFF_ALT ...
    wp = v.next_wp                                                # ... loitering its point
    n, e = flat_ne_m(wp.lat_rad, wp.lon_rad, IC.lat_rad, IC.lon_rad)
    assert abs(n) < 5.0 and e > 200.0                             # TKOFF_DIST ahead, east
    d = math.hypot(*flat_ne_m(s.lat_rad, s.lon_rad, wp.lat_rad, wp.lon_rad))
    assert d == pytest.approx(400.0, abs=40.0)                    # WP_LOITER_RAD
    assert v.home().alt_m == pytest.approx(GROUND_M)              # home stays on the ground
