"""The ArduPlane personality (uav_bridge.arduplane), case by case against ArduPlane's own
behaviour (the rules cited in the module and in uav_bridge/README.md's table).

In-process: real pymavlink messages packed by a "ground station" and decoded again, the
point-mass flight model for the flying cases. No sockets.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import (
    FORCE_DISARM_MAGIC,
    MODE_AUTO,
    MODE_CIRCLE,
    MODE_CRUISE,
    MODE_FBWB,
    MODE_GUIDED,
    MODE_LOITER,
    MODE_RTL,
)
from rdv.uav_bridge.arduplane import ATTITUDE_TIMEOUT_S, ArduPlane
from rdv.uav_bridge.navigation import flat_ne_m
from rdv.uav_bridge.pointmass_backend import PointMassBackend
from rdv.uav_bridge.state import InitialCondition
from rdv.uav_bridge.vehicle import ParamError, VehicleConfig

pytestmark = pytest.mark.unit

SYSID = 7
LAT0, LON0, ALT0 = 47.4, 8.5, 1000.0
HOME_ALT = 400.0          # the ground below an air start: the origin's altitude
A = mv


class _Null:
    def write(self, data: bytes) -> None:
        pass


GCS = mv.MAVLink(_Null(), 255, 190)
DECODER = mv.MAVLink(_Null(), 0, 0)


def wire_msg(msg: Any) -> Any:
    out = DECODER.parse_buffer(msg.pack(GCS))
    assert out and len(out) == 1
    return out[0]


class Rig:
    """An ArduPlane personality on a point-mass aircraft at (LAT0, LON0, ALT0) heading north."""

    def __init__(self, **params: float) -> None:
        ic = InitialCondition(math.radians(LAT0), math.radians(LON0), ALT0, 0.0, 50.0)
        self.backend = PointMassBackend(ic)
        cfg = VehicleConfig(SYSID, GeodeticPoint.from_degrees(LAT0, LON0, 400.0), 50.0,
                            min_interval_s=self.backend.dt_s, params=tuple(params.items()))
        self.v = ArduPlane(cfg, mv.MAVLink(_Null(), SYSID, 1), self.backend.envelope,
                           self.backend.state)
        self.v.replies()          # HOME_POSITION and GPS_GLOBAL_ORIGIN, sent at start
        self.t = 0.0

    @property
    def s(self) -> Any:
        return self.backend.state

    def send(self, msg: Any) -> list[Any]:
        self.v.handle(wire_msg(msg), self.t, self.s)
        return self.v.replies()

    def cmd(self, command: int, *p: float, target: int = SYSID) -> list[Any]:
        params = list(p) + [0.0] * (7 - len(p))
        return self.send(GCS.command_long_encode(target, 1, command, 0, *params))

    def cmd_int(self, command: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                frame=mv.MAV_FRAME_GLOBAL) -> list[Any]:
        return self.send(GCS.command_int_encode(SYSID, 1, frame, command, 0, 0, p1, p2, p3, p4,
                                                x, y, z))

    def result(self, out: list[Any], command: int) -> int:
        acks = [m.result for m in out if m.get_type() == "COMMAND_ACK" and m.command == command]
        assert len(acks) == 1, out
        return acks[0]

    def mode(self, number: int) -> int:
        return self.result(self.cmd(A.MAV_CMD_DO_SET_MODE, 1, number), A.MAV_CMD_DO_SET_MODE)

    def fly(self, seconds: float) -> None:
        for _ in range(round(seconds / self.backend.dt_s)):
            target = self.v.control_target(self.t, self.s)
            self.backend.step(target)
            self.t += self.backend.dt_s
            self.v.outgoing(self.t, self.s)

    def distance_to(self, lat_deg: float, lon_deg: float) -> float:
        n, e = flat_ne_m(self.s.lat_rad, self.s.lon_rad, math.radians(lat_deg),
                         math.radians(lon_deg))
        return math.hypot(n, e)


def offset(north_m: float, east_m: float) -> tuple[float, float]:
    return (LAT0 + north_m / 111_195.0,
            LON0 + east_m / (111_195.0 * math.cos(math.radians(LAT0))))


def e7(deg: float) -> int:
    return round(deg * 1e7)


# ------------------------------------------------------------------------- identity


def test_heartbeat_is_arduplane_fbwb_armed_with_arduplanes_base_mode() -> None:
    r = Rig()
    hb = r.v.heartbeat()
    assert (hb.type, hb.autopilot, hb.custom_mode) == (A.MAV_TYPE_FIXED_WING,
                                                       A.MAV_AUTOPILOT_ARDUPILOTMEGA, MODE_FBWB)
    assert hb.base_mode == 209 and hb.system_status == A.MAV_STATE_ACTIVE   # 0xD1 armed FBW
    assert r.mode(MODE_GUIDED) == A.MAV_RESULT_ACCEPTED
    assert r.v.heartbeat().base_mode == 217                                 # 0xD9 guided


def test_default_streams_are_arduplanes_one_hertz() -> None:
    r = Rig()
    counts: dict[str, int] = {}
    for k in range(1, 50 * 4):                 # (0, 4) s
        for m in r.v.outgoing(k / 50.0, r.s):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    for name in ("HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD",
                 "NAV_CONTROLLER_OUTPUT", "POSITION_TARGET_GLOBAL_INT", "MISSION_CURRENT",
                 "SYSTEM_TIME", "EKF_STATUS_REPORT", "BATTERY_STATUS", "WIND", "AHRS",
                 "RAW_IMU", "SIMSTATE", "TERRAIN_REPORT"):
        assert counts[name] == 4, (name, counts)
    assert "HOME_POSITION" not in counts and "AUTOPILOT_VERSION" not in counts


def test_autopilot_version_capabilities_match_what_the_bridge_answers() -> None:
    r = Rig()
    out = r.cmd(A.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    av = next(m for m in out if m.get_type() == "AUTOPILOT_VERSION")
    caps = av.capabilities
    for bit in (A.MAV_PROTOCOL_CAPABILITY_MISSION_INT, A.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                A.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET, A.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                A.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
                A.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT):
        assert caps & bit, bit
    for bit in (A.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                A.MAV_PROTOCOL_CAPABILITY_FTP, A.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE):
        assert not caps & bit, bit
    assert av.flight_sw_version >> 16 == (4 << 8) | 6
    assert r.result(r.cmd(A.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0),
                    A.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) == A.MAV_RESULT_FAILED


# ------------------------------------------------------------------------- modes


@pytest.mark.parametrize("number, result", [
    (MODE_FBWB, A.MAV_RESULT_ACCEPTED), (MODE_CRUISE, A.MAV_RESULT_ACCEPTED),
    (MODE_LOITER, A.MAV_RESULT_ACCEPTED), (MODE_CIRCLE, A.MAV_RESULT_ACCEPTED),
    (MODE_RTL, A.MAV_RESULT_ACCEPTED), (MODE_GUIDED, A.MAV_RESULT_ACCEPTED),
    (0, A.MAV_RESULT_ACCEPTED),     # MANUAL: flown with SITL's sticks (a glide)
    (5, A.MAV_RESULT_ACCEPTED),     # FBWA, likewise
    (16, A.MAV_RESULT_FAILED),      # INITIALISING: not a mode to choose
    (17, A.MAV_RESULT_FAILED),      # QSTABILIZE: "Q_ENABLE 0"
    (24, A.MAV_RESULT_FAILED),      # THERMAL: "Flight mode change failed"
    (9, A.MAV_RESULT_FAILED),       # no such mode
    (99, A.MAV_RESULT_FAILED)])
def test_do_set_mode_results(number: int, result: int) -> None:
    r = Rig()
    out = r.cmd(A.MAV_CMD_DO_SET_MODE, 1, number)
    assert r.result(out, A.MAV_CMD_DO_SET_MODE) == result
    texts = [m.text for m in out if m.get_type() == "STATUSTEXT"]
    if number in (9, 16, 99):
        assert texts == [f"No such mode {number}"]
    elif result == A.MAV_RESULT_FAILED:
        assert texts == ["Q_ENABLE 0" if number == 17 else "Flight mode change failed"]
        assert r.v.mode == MODE_FBWB
    else:
        assert r.v.mode == number
        if number != MODE_FBWB:        # the new mode's HEARTBEAT goes out at once
            assert any(m.get_type() == "HEARTBEAT" and m.custom_mode == number for m in out)


def test_mode_without_the_custom_flag_is_denied_and_set_mode_gets_no_ack() -> None:
    r = Rig()
    assert r.result(r.cmd(A.MAV_CMD_DO_SET_MODE, 0, MODE_GUIDED),
                    A.MAV_CMD_DO_SET_MODE) == A.MAV_RESULT_DENIED
    out = r.send(GCS.set_mode_encode(SYSID, A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_LOITER))
    assert r.v.mode == MODE_LOITER
    assert not [m for m in out if m.get_type() == "COMMAND_ACK"]


def test_auto_without_a_mission_goes_to_rtl() -> None:
    r = Rig()
    out = r.cmd(A.MAV_CMD_DO_SET_MODE, 1, MODE_AUTO)
    assert r.result(out, A.MAV_CMD_DO_SET_MODE) == A.MAV_RESULT_ACCEPTED
    assert r.v.mode == MODE_RTL
    assert "Mission complete, changing mode to RTL" in [m.text for m in out
                                                         if m.get_type() == "STATUSTEXT"]
    assert r.result(r.cmd(A.MAV_CMD_MISSION_START, 1), A.MAV_CMD_MISSION_START) == \
        A.MAV_RESULT_DENIED


def test_nav_loiter_unlim_and_return_to_launch_switch_mode() -> None:
    r = Rig()
    assert r.result(r.cmd(A.MAV_CMD_NAV_LOITER_UNLIM), A.MAV_CMD_NAV_LOITER_UNLIM) == \
        A.MAV_RESULT_ACCEPTED
    assert r.v.mode == MODE_LOITER
    assert r.result(r.cmd(A.MAV_CMD_NAV_RETURN_TO_LAUNCH), A.MAV_CMD_NAV_RETURN_TO_LAUNCH) == \
        A.MAV_RESULT_ACCEPTED
    assert r.v.mode == MODE_RTL


def test_loiter_circles_where_it_was_entered_at_wp_loiter_rad() -> None:
    r = Rig(WP_LOITER_RAD=400)
    lat, lon = math.degrees(r.s.lat_rad), math.degrees(r.s.lon_rad)
    r.mode(MODE_LOITER)
    r.fly(200.0)
    assert r.distance_to(lat, lon) == pytest.approx(400.0, abs=25.0)
    assert r.s.roll_rad > 0.2                       # clockwise: a right bank
    assert r.s.alt_m == pytest.approx(ALT0, abs=15.0)


def test_circle_is_a_fixed_bank_of_a_third_of_the_roll_limit() -> None:
    r = Rig()
    r.mode(MODE_CIRCLE)
    r.fly(20.0)
    assert math.degrees(r.s.roll_rad) == pytest.approx(45.0 / 3.0, abs=1.0)


def test_rtl_flies_home_at_rtl_altitude() -> None:
    r = Rig(RTL_ALTITUDE=60, RTL_RADIUS=-350)
    r.mode(MODE_GUIDED)
    lat, lon = offset(3000.0, 0.0)
    r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 1, 0, 0, e7(lat), e7(lon), ALT0)
    r.fly(60.0)                                   # away from home
    r.mode(MODE_RTL)
    r.fly(300.0)
    assert r.distance_to(LAT0, LON0) == pytest.approx(350.0, abs=30.0)
    assert r.s.alt_m == pytest.approx(HOME_ALT + 60.0, abs=10.0)
    assert r.s.roll_rad < -0.2                     # RTL_RADIUS < 0: counter-clockwise


def test_cruise_locks_its_ground_course() -> None:
    r = Rig()
    r.mode(MODE_GUIDED)
    r.fly(1.0)
    r.mode(MODE_CRUISE)
    course = r.s.course_rad
    r.fly(60.0)
    assert abs(wire.euler_from_quaternion(1, 0, 0, 0)[0]) == 0.0
    assert abs(math.remainder(r.s.course_rad - course, 2 * math.pi)) < math.radians(3.0)


# ------------------------------------------------------------------------- guided


def test_reposition_flies_to_the_point_and_loiters_it_counter_clockwise_at_param3() -> None:
    r = Rig()
    lat, lon = offset(3000.0, 2000.0)
    out = r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, A.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 441,
                    1, e7(lat), e7(lon), ALT0 + 50.0)
    assert r.result(out, A.MAV_CMD_DO_REPOSITION) == A.MAV_RESULT_ACCEPTED
    assert r.v.mode == MODE_GUIDED
    r.fly(300.0)
    assert r.distance_to(lat, lon) == pytest.approx(441.0, abs=25.0)
    assert r.s.roll_rad < -0.2                     # param4 ≠ 0: counter-clockwise
    assert r.s.alt_m == pytest.approx(ALT0 + 50.0, abs=10.0)
    assert r.v.counters.ignored_total == 0


def test_reposition_direction_is_param4_not_the_sign_of_param3() -> None:
    """ArduPlane 4.6.2 reads the loiter direction from param4 (NaN/0 clockwise) and uses
    only a positive param3 as the radius (GCS_Mavlink.cpp:
    handle_command_int_do_reposition); a negative param3 keeps the radius it had."""
    r = Rig()
    lat, lon = offset(1500.0, 0.0)
    r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 1, 441, math.nan, e7(lat), e7(lon), ALT0)
    assert r.v._loiter() == (441.0, False)         # NaN param4: clockwise
    r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 0, -300, 0, e7(lat), e7(lon), ALT0)
    assert r.v._loiter() == (441.0, False)         # negative param3: radius kept, CW
    r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 0, 300, 1, e7(lat), e7(lon), ALT0)
    assert r.v._loiter() == (300.0, True)
    # A radius past uint16 is bounded as ArduPlane bounds it on hardware, where the float
    # conversion of constrain_int32(fabsf(radius), 0, UINT16_MAX) saturates (4.6.2
    # mode_guided.cpp: set_radius_and_direction); the 4.6.2 SITL aborts on 1e30 instead.
    for huge in (1e30, math.inf):
        out = r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 0, huge, 0, e7(lat), e7(lon), ALT0)
        assert r.result(out, A.MAV_CMD_DO_REPOSITION) == A.MAV_RESULT_ACCEPTED
        assert r.v._loiter() == (65535.0, False)


def test_reposition_refusals() -> None:
    r = Rig()
    lat, lon = offset(1000.0, 0.0)
    # Not in GUIDED and no change-mode flag: FAILED, nothing changes.
    assert r.result(r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 0, 0, 0, e7(lat), e7(lon), ALT0),
                    A.MAV_CMD_DO_REPOSITION) == A.MAV_RESULT_FAILED
    assert r.v.mode == MODE_FBWB
    # lat = lon = 0 ("use current"), a bad latitude, a local frame, NaN z: DENIED.
    for args, frame in (((0, 0, ALT0), A.MAV_FRAME_GLOBAL), ((e7(91.0), 0, ALT0),
                        A.MAV_FRAME_GLOBAL), ((e7(lat), e7(lon), ALT0), A.MAV_FRAME_LOCAL_NED),
                        ((e7(lat), e7(lon), math.nan), A.MAV_FRAME_GLOBAL)):
        assert r.result(r.cmd_int(A.MAV_CMD_DO_REPOSITION, 0, 1, 0, 0, *args, frame=frame),
                        A.MAV_CMD_DO_REPOSITION) == A.MAV_RESULT_DENIED
    # As COMMAND_LONG (a location command with no default frame): UNSUPPORTED.
    assert r.result(r.cmd(A.MAV_CMD_DO_REPOSITION, 0, 1, 0, 0, lat, lon, ALT0),
                    A.MAV_CMD_DO_REPOSITION) == A.MAV_RESULT_UNSUPPORTED
    # param1 (ground speed) is never read: counted as ignored.
    r.cmd_int(A.MAV_CMD_DO_REPOSITION, 20.0, 1, 0, 0, e7(lat), e7(lon), ALT0)
    assert r.v.counters.ignored["DO_REPOSITION.param1"] == 1


def test_mission_item_current_2_guides_only_in_guided_and_3_changes_altitude() -> None:
    r = Rig()
    lat, lon = offset(2000.0, 0.0)

    def item(current: int, alt: float, frame: int = A.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> int:
        out = r.send(GCS.mission_item_int_encode(SYSID, 1, 0, frame, A.MAV_CMD_NAV_WAYPOINT,
                                                 current, 0, 0, 0, 0, 0, e7(lat), e7(lon), alt))
        return next(m.type for m in out if m.get_type() == "MISSION_ACK")

    assert item(2, 100.0) == A.MAV_MISSION_ERROR           # not GUIDED: refused, no switch
    assert r.v.mode == MODE_FBWB
    assert item(3, 150.0) == A.MAV_MISSION_ACCEPTED         # any mode: altitude only
    assert r.v.next_wp.alt_m == pytest.approx(HOME_ALT + 150.0)   # relative to home
    r.mode(MODE_GUIDED)
    assert item(2, 100.0) == A.MAV_MISSION_ACCEPTED
    assert math.degrees(r.v.next_wp.lat_rad) == pytest.approx(lat, abs=1e-6)
    assert item(2, 100.0, frame=A.MAV_FRAME_LOCAL_NED) == A.MAV_MISSION_UNSUPPORTED_FRAME


def test_set_position_target_global_int_is_altitude_only_in_guided() -> None:
    r = Rig()
    lat, lon = offset(5000.0, 0.0)

    def target(mask: int, frame: int = A.MAV_FRAME_GLOBAL_INT) -> list[Any]:
        return r.send(GCS.set_position_target_global_int_encode(
            0, SYSID, 1, frame, mask, e7(lat), e7(lon), ALT0 + 80.0, 5, 0, 0, 0, 0, 0, 0, 0))

    target(0)
    assert r.v.counters.ignored["SET_POSITION_TARGET_GLOBAL_INT"] == 1     # not GUIDED
    r.mode(MODE_GUIDED)
    wp = r.v.next_wp
    target(0)                         # 4.6.2: a mask of 0 (use everything) uses no altitude
    assert r.v.next_wp.alt_m == pytest.approx(wp.alt_m)
    target(0b1100_0000_0000)                      # yaw and yaw rate ignored: the altitude
    assert r.v.next_wp.alt_m == pytest.approx(ALT0 + 80.0)
    assert r.v.next_wp.lat_rad == wp.lat_rad                              # lat/lon unused
    assert r.v.counters.ignored["SET_POSITION_TARGET_GLOBAL_INT.position"] == 2
    assert r.v.counters.ignored["SET_POSITION_TARGET_GLOBAL_INT.velocity"] == 2
    out = target(0, frame=A.MAV_FRAME_LOCAL_NED)
    text = "Invalid coord frame in SET_POSTION_TARGET_GLOBAL_INT"   # 4.6.2's spelling
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == [
        "Unknown mavlink coordinate frame 1", text[:50], text[50:]]     # chunks of 50
    r.v.counters.ignored.clear()
    target(0b0000_1101_1111_1011 | 4)                     # everything ignored, Z too
    assert r.v.counters.ignored_total == 0


def test_set_position_target_local_ned_is_a_relative_climb_that_ignores_type_mask() -> None:
    r = Rig()
    r.mode(MODE_GUIDED)
    alt0 = r.v.next_wp.alt_m

    def local(frame: int, z: float, mask: int = 0b0000_1101_1100_0111) -> list[Any]:
        return r.send(GCS.set_position_target_local_ned_encode(
            0, SYSID, 1, frame, mask, 0, 0, z, 30.0, 0, 0, 0, 0, 0, 0, 0))

    out = local(A.MAV_FRAME_LOCAL_OFFSET_NED, -20.0)       # velocity-only mask, z = −20
    assert r.v.next_wp.alt_m == pytest.approx(alt0 + 20.0)
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == [
        f"Change alt to {alt0 + 20.0 - HOME_ALT:.1f}"]                  # above home
    local(A.MAV_FRAME_LOCAL_OFFSET_NED, -20.0)              # it accumulates
    assert r.v.next_wp.alt_m == pytest.approx(alt0 + 40.0)
    assert r.v.counters.ignored["SET_POSITION_TARGET_LOCAL_NED.velocity"] == 2
    assert r.v.counters.ignored["SET_POSITION_TARGET_LOCAL_NED.type_mask"] == 2
    local(A.MAV_FRAME_LOCAL_NED, -20.0)                    # another frame: dropped
    assert r.v.next_wp.alt_m == pytest.approx(alt0 + 40.0)
    assert r.v.counters.ignored["SET_POSITION_TARGET_LOCAL_NED.frame"] == 1


def test_set_attitude_target_roll_only_then_the_3_s_timeout() -> None:
    r = Rig()
    r.mode(MODE_GUIDED)
    q = wire.quaternion_from_euler(math.radians(-30.0), math.radians(10.0), 1.0)
    roll_only = 0x80 | 0x02 | 0x04 | 0x40                  # attitude ignored, roll selected
    r.send(GCS.set_attitude_target_encode(0, SYSID, 1, roll_only, q, 0, 0, 0, 0))
    assert r.v.counters.ignored_total == 0
    r.fly(ATTITUDE_TIMEOUT_S - 0.5)
    assert math.degrees(r.s.roll_rad) == pytest.approx(-30.0, abs=2.0)
    r.fly(8.0)                                             # stale: back to the loiter
    assert r.v.guided_timeouts == 1
    assert math.degrees(r.s.roll_rad) > 0.0                # the default loiter is clockwise
    # The full attitude (mask 0) also takes the yaw, which the bridge does not fly.
    r.send(GCS.set_attitude_target_encode(0, SYSID, 1, 0, q, 0.1, 0, 0, 0.5))
    assert r.v.counters.ignored["SET_ATTITUDE_TARGET.yaw"] == 1
    assert r.v.counters.ignored["SET_ATTITUDE_TARGET.body_rates"] == 1
    r.mode(MODE_LOITER)
    r.send(GCS.set_attitude_target_encode(0, SYSID, 1, roll_only, q, 0, 0, 0, 0))
    assert r.v.counters.ignored["SET_ATTITUDE_TARGET"] == 1   # only in GUIDED


def test_guided_change_commands_results_and_effect() -> None:
    r = Rig()
    spd, alt, hdg = (A.MAV_CMD_GUIDED_CHANGE_SPEED, A.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                     A.MAV_CMD_GUIDED_CHANGE_HEADING)
    assert r.result(r.cmd(spd, 0, 40.0), spd) == A.MAV_RESULT_FAILED       # not GUIDED
    assert r.result(r.cmd(alt, 0, 0, 0, 0, 0, 0, 100.0), alt) == A.MAV_RESULT_FAILED
    assert r.result(r.cmd(hdg, 0, 90.0), hdg) == A.MAV_RESULT_FAILED
    r.mode(MODE_GUIDED)
    assert r.result(r.cmd(spd, 1, 40.0), spd) == A.MAV_RESULT_DENIED       # ground speed
    assert r.result(r.cmd(spd, 0, 70.0), spd) == A.MAV_RESULT_DENIED       # > AIRSPEED_MAX
    assert r.result(r.cmd(spd, 0, 40.0), spd) == A.MAV_RESULT_ACCEPTED
    assert r.result(r.cmd(alt, 0, 0, 0, 0, 0, 0, 0.0), alt) == A.MAV_RESULT_DENIED   # z = 0
    climb_to = ALT0 + 60.0 - HOME_ALT                       # relative to home
    assert r.result(r.cmd(alt, 0, 0, 2.0, 0, 0, 0, climb_to), alt) == A.MAV_RESULT_ACCEPTED
    assert r.result(r.cmd(hdg, 0, 360.0), hdg) == A.MAV_RESULT_DENIED
    assert r.result(r.cmd(hdg, 2, 90.0), hdg) == A.MAV_RESULT_DENIED       # 4.6: no "default"
    assert r.result(r.cmd(hdg, 0, 90.0, 3.0), hdg) == A.MAV_RESULT_ACCEPTED
    r.fly(80.0)
    assert r.s.eas_mps == pytest.approx(40.0, abs=1.5)
    assert r.s.alt_m == pytest.approx(ALT0 + 60.0, abs=5.0)       # above home, 2 m/s
    assert math.degrees(r.s.course_rad) == pytest.approx(90.0, abs=3.0)
    r.mode(MODE_LOITER)
    r.mode(MODE_GUIDED)                                     # a mode change resets them
    assert r.v.guided.heading_rad is None and r.v.guided.speed_target_eas is None


def test_do_change_speed_only_in_guided_or_auto() -> None:
    r = Rig()
    c = A.MAV_CMD_DO_CHANGE_SPEED
    assert r.result(r.cmd(c, 0, 40.0, -1), c) == A.MAV_RESULT_FAILED         # FBWB
    r.mode(MODE_GUIDED)
    out = r.cmd(c, 0, 40.0, -1)
    assert r.result(out, c) == A.MAV_RESULT_ACCEPTED
    assert "Set airspeed 40 m/s" in [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert r.result(r.cmd(c, 0, 80.0, -1), c) == A.MAV_RESULT_FAILED       # out of range
    assert r.result(r.cmd(c, 0, 80.0, 60), c) == A.MAV_RESULT_ACCEPTED     # throttle 60 %
    assert r.v.param("TRIM_THROTTLE") == 60
    assert r.result(r.cmd(c, 1, 30.0, -1), c) == A.MAV_RESULT_ACCEPTED     # ground speed
    assert r.v.counters.ignored["DO_CHANGE_SPEED.groundspeed"] == 1


# ------------------------------------------------------------------------- ground station


def test_arming_sets_home_and_disarm_in_flight_needs_the_magic() -> None:
    r = Rig()
    c = A.MAV_CMD_COMPONENT_ARM_DISARM
    assert r.result(r.cmd(c, 0), c) == A.MAV_RESULT_FAILED               # flying
    home = r.v.home()
    assert r.result(r.cmd(c, 3), c) == A.MAV_RESULT_UNSUPPORTED
    assert r.result(r.cmd(c, 0, FORCE_DISARM_MAGIC), c) == A.MAV_RESULT_ACCEPTED
    assert not r.v.armed
    r.fly(10.0)
    out = r.cmd(c, 1)
    assert r.result(out, c) == A.MAV_RESULT_ACCEPTED
    assert "Throttle armed" in [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert r.v.home() == home                        # in the air home stays on the ground


def test_home_position_commands() -> None:
    r = Rig()
    out = r.cmd(A.MAV_CMD_GET_HOME_POSITION)
    assert r.result(out, A.MAV_CMD_GET_HOME_POSITION) == A.MAV_RESULT_ACCEPTED
    home = next(m for m in out if m.get_type() == "HOME_POSITION")
    assert home.latitude == e7(LAT0) and home.altitude == round(HOME_ALT * 1000)
    assert [m for m in out if m.get_type() == "GPS_GLOBAL_ORIGIN"]
    out = r.cmd(A.MAV_CMD_REQUEST_MESSAGE, A.MAVLINK_MSG_ID_HOME_POSITION)
    assert r.result(out, A.MAV_CMD_REQUEST_MESSAGE) == A.MAV_RESULT_ACCEPTED
    assert [m for m in out if m.get_type() == "HOME_POSITION"]
    assert r.result(r.cmd(A.MAV_CMD_REQUEST_MESSAGE, A.MAVLINK_MSG_ID_RAW_IMU),
                    A.MAV_CMD_REQUEST_MESSAGE) == A.MAV_RESULT_ACCEPTED
    assert r.result(r.cmd(A.MAV_CMD_REQUEST_MESSAGE, 9999),
                    A.MAV_CMD_REQUEST_MESSAGE) == A.MAV_RESULT_FAILED


def test_timesync_is_answered_with_the_vehicle_time() -> None:
    r = Rig()
    r.t = 12.5
    out = r.send(GCS.timesync_encode(0, 123456789))
    ts = next(m for m in out if m.get_type() == "TIMESYNC")
    assert ts.ts1 == 123456789 and ts.tc1 == int(12.5e9)
    assert r.send(GCS.timesync_encode(5, 1)) == []          # a reply to nobody's request


def test_request_data_stream_sets_group_rates() -> None:
    r = Rig()
    r.send(GCS.request_data_stream_encode(SYSID, 1, A.MAV_DATA_STREAM_POSITION, 10, 1))
    assert r.v.stream_interval(A.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == pytest.approx(0.1)
    r.send(GCS.request_data_stream_encode(SYSID, 1, A.MAV_DATA_STREAM_ALL, 4, 0))
    assert r.v.stream_interval(A.MAVLINK_MSG_ID_ATTITUDE) is None


def test_parameters_have_arduplanes_names_and_types() -> None:
    r = Rig()
    out = r.send(GCS.param_request_read_encode(SYSID, 1, b"SYSID_THISMAV", -1))
    pv = out[0]
    assert (pv.param_id, pv.param_value, pv.param_type) == ("SYSID_THISMAV", SYSID,
                                                            A.MAV_PARAM_TYPE_INT16)
    assert pv.param_index == 65535                          # asked by name
    assert r.send(GCS.param_request_read_encode(SYSID, 1, b"ARSPD_FBW_MIN", -1)) == []
    out = r.send(GCS.param_set_encode(SYSID, 1, b"WP_LOITER_RAD", 350.0,
                                      A.MAV_PARAM_TYPE_INT16))
    assert out[0].param_value == 350.0 and r.v.param("WP_LOITER_RAD") == 350
    out = r.send(GCS.param_set_encode(SYSID, 1, b"AIRSPEED_MIN", 10.0, A.MAV_PARAM_TYPE_INT16))
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == ["Param write denied"]
    listing = r.send(GCS.param_request_list_encode(SYSID, 1))
    assert [m.param_index for m in listing] == list(range(len(listing)))
    assert {m.param_count for m in listing} == {len(listing)}
    with pytest.raises(ParamError):
        Rig(NO_SUCH_PARAM=1)
    with pytest.raises(ParamError):
        Rig(AIRSPEED_MAX=99)                                # read-only


def test_mission_download_is_empty_and_uploads_are_refused() -> None:
    r = Rig()
    out = r.send(GCS.mission_request_list_encode(SYSID, 1, 0))
    assert out[0].get_type() == "MISSION_COUNT" and out[0].count == 0
    out = r.send(GCS.mission_request_int_encode(SYSID, 1, 0, 0))
    item = out[0]
    assert item.get_type() == "MISSION_ITEM_INT" and item.x == e7(LAT0) and item.seq == 0
    out = r.send(GCS.mission_count_encode(SYSID, 1, 3, 0))
    assert out[0].type == A.MAV_MISSION_DENIED


def test_gcs_failsafe_follows_fs_gcs_enabl() -> None:
    r = Rig(FS_GCS_ENABL=1, FS_LONG_TIMEOUT=5)
    r.mode(MODE_LOITER)
    r.send(GCS.heartbeat_encode(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    r.fly(6.0)
    assert r.v.failsafe and r.v.counters.failsafe_entries == 1
    assert r.v.heartbeat().system_status == A.MAV_STATE_CRITICAL
    assert r.v.mode == MODE_RTL                      # FS_LONG_ACTN 0 from LOITER: RTL
    r.send(GCS.heartbeat_encode(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    r.fly(0.5)
    assert not r.v.failsafe and r.v.mode == MODE_RTL  # recovery keeps the mode
    quiet = Rig()                                     # default FS_GCS_ENABL = 0: never
    quiet.send(GCS.heartbeat_encode(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    quiet.fly(10.0)
    assert not quiet.v.failsafe


def test_unknown_messages_and_commands() -> None:
    r = Rig()
    out = r.cmd(65000)
    assert r.result(out, 65000) == A.MAV_RESULT_UNSUPPORTED
    assert r.result(r.cmd(A.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 100),
                    A.MAV_CMD_NAV_TAKEOFF) == A.MAV_RESULT_FAILED           # not a quadplane
    r.send(GCS.manual_control_encode(SYSID, 0, 0, 500, 0, 0))
    assert r.v.counters.ignored["MANUAL_CONTROL"] == 1
    assert r.cmd(A.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=SYSID + 1) == []  # not for us
