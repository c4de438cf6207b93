"""MAVLink vehicle semantics (uav_bridge.vehicle), in-process: no sockets, no physics.

Messages are real pymavlink messages, packed by a "ground station" encoder and decoded
again, so the vehicle sees exactly what it would see from the wire.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.inner_loops import Envelope
from rdv.uav_bridge.state import AircraftState
from rdv.uav_bridge.vehicle import (
    FAILSAFE_HEALTH_BIT,
    FORCE_DISARM_MAGIC,
    MODE_FBWB,
    MODE_GUIDED,
    PX4_OFFBOARD_PACKED,
    Vehicle,
    VehicleConfig,
)

pytestmark = pytest.mark.unit

SYSID = 7


class _Null:
    def write(self, data: bytes) -> None:
        pass


GCS = mv.MAVLink(_Null(), 255, 190)
DECODER = mv.MAVLink(_Null(), 0, 0)


def wire_msg(msg: Any) -> Any:
    """``msg`` as the vehicle would receive it: packed by the GCS, then decoded."""
    out = DECODER.parse_buffer(msg.pack(GCS))
    assert out and len(out) == 1
    return out[0]


def state(**kw: float) -> AircraftState:
    base = dict(time_s=0.0, lat_rad=math.radians(47.0), lon_rad=math.radians(8.0),
                alt_m=1000.0, v_north_mps=50.0, v_east_mps=0.0, v_down_mps=0.0, roll_rad=0.0,
                pitch_rad=0.02, yaw_rad=0.0, roll_rate_rps=0.0, pitch_rate_rps=0.0,
                yaw_rate_rps=0.0, airspeed_mps=50.0, eas_mps=47.6, alpha_rad=0.02,
                beta_rad=0.0, throttle=0.7, air_density_kgpm3=1.11)
    base.update(kw)
    return AircraftState(**base)


S = state()


def make_vehicle(**kw: Any) -> Vehicle:
    cfg = VehicleConfig(system_id=SYSID, origin=GeodeticPoint.from_degrees(47.0, 8.0, 0.0),
                        cruise_airspeed_mps=50.0, **kw)
    return Vehicle(cfg, mv.MAVLink(_Null(), SYSID, 1), Envelope(), S)


def send(v: Vehicle, msg: Any, t: float = 0.0) -> list[Any]:
    v.handle(wire_msg(msg), t, S)
    return v.outgoing(t, S)


def acks(out: list[Any]) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in out if m.get_type() == "COMMAND_ACK"]


def cmd(v: Vehicle, command: int, *p: float, target: int = SYSID, t: float = 0.0
        ) -> list[Any]:
    params = list(p) + [0.0] * (7 - len(p))
    return send(v, GCS.command_long_encode(target, 1, command, 0, *params), t)


def test_heartbeat_identity() -> None:
    v = make_vehicle()
    hb = [m for m in v.outgoing(0.0, S) if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 1
    h = hb[0]
    assert h.type == mv.MAV_TYPE_FIXED_WING
    assert h.autopilot == mv.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert h.custom_mode == MODE_FBWB
    assert h.base_mode & mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert h.base_mode & mv.MAV_MODE_FLAG_SAFETY_ARMED        # air start: armed
    assert h.system_status == mv.MAV_STATE_ACTIVE


def count_streams(v: Vehicle, seconds: float, dt: float = 1.0 / 120.0) -> dict[str, int]:
    counts: dict[str, int] = {}
    for k in range(1, round(seconds / dt) + 1):
        for m in v.outgoing(k * dt, S):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    return counts


def test_default_telemetry_rates() -> None:
    v = make_vehicle()
    v.outgoing(0.0, S)
    c = count_streams(v, 2.0)
    for name in ("SYS_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
                 "VFR_HUD"):
        assert c[name] == 20, name                          # 10 Hz
    assert c["HEARTBEAT"] == 2                               # 1 Hz
    assert "AUTOPILOT_VERSION" not in c and "HOME_POSITION" not in c


def test_set_message_interval() -> None:
    v = make_vehicle()
    out = cmd(v, mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAVLINK_MSG_ID_ATTITUDE, 20_000)
    assert acks(out) == [(mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAV_RESULT_ACCEPTED)]
    out = cmd(v, mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAVLINK_MSG_ID_VFR_HUD, -1)
    assert acks(out)[0][1] == mv.MAV_RESULT_ACCEPTED
    cmd(v, mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAVLINK_MSG_ID_HOME_POSITION, 500_000)
    c = count_streams(v, 2.0)
    assert c["ATTITUDE"] in (100, 101)                       # 50 Hz
    assert "VFR_HUD" not in c
    assert c["HOME_POSITION"] in (4, 5)
    # Faster than the model steps: once per step.
    cmd(v, mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAVLINK_MSG_ID_ATTITUDE, 1)
    assert count_streams(v, 1.0)["ATTITUDE"] in (120, 121)
    # Back to the default.
    cmd(v, mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAVLINK_MSG_ID_ATTITUDE, 0)
    assert count_streams(v, 1.0)["ATTITUDE"] in (10, 11)
    # GET_MESSAGE_INTERVAL answers MESSAGE_INTERVAL.
    out = cmd(v, mv.MAV_CMD_GET_MESSAGE_INTERVAL, mv.MAVLINK_MSG_ID_VFR_HUD)
    mi = [m for m in out if m.get_type() == "MESSAGE_INTERVAL"]
    assert mi and mi[0].interval_us == -1


@pytest.mark.parametrize("p1, p2", [(9999, 100_000), (mv.MAVLINK_MSG_ID_ATTITUDE, -5),
                                    (30.5, 100_000), (math.nan, 0)])
def test_set_message_interval_denied(p1: float, p2: float) -> None:
    v = make_vehicle()
    assert acks(cmd(v, mv.MAV_CMD_SET_MESSAGE_INTERVAL, p1, p2)) == [
        (mv.MAV_CMD_SET_MESSAGE_INTERVAL, mv.MAV_RESULT_DENIED)]


def test_unsupported_and_bad_commands_are_nacked() -> None:
    v = make_vehicle()
    assert acks(cmd(v, mv.MAV_CMD_NAV_TAKEOFF)) == [(mv.MAV_CMD_NAV_TAKEOFF,
                                                     mv.MAV_RESULT_UNSUPPORTED)]
    assert acks(cmd(v, 65000)) == [(65000, mv.MAV_RESULT_UNSUPPORTED)]
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 3.0))[0][1] == mv.MAV_RESULT_DENIED
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, math.inf))[0][1] == \
        mv.MAV_RESULT_DENIED
    # Addressed to someone else: silence.
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, target=SYSID + 1)) == []
    # Broadcast (target 0) is for us.
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, target=0))[0][1] == \
        mv.MAV_RESULT_ACCEPTED
    # The ACK is addressed back to the sender.
    ack = next(m for m in cmd(v, 65000) if m.get_type() == "COMMAND_ACK")
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_arm_disarm_in_flight() -> None:
    v = make_vehicle()
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))[0][1] == mv.MAV_RESULT_ACCEPTED
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 0.0))[0][1] == mv.MAV_RESULT_DENIED
    assert v.armed
    out = cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM_MAGIC)
    assert acks(out)[0][1] == mv.MAV_RESULT_ACCEPTED and not v.armed
    t = v.control_target(0.0, S)
    assert t.throttle == 0.0 and t.roll_rad == 0.0 and t.gamma_rad is not None
    hb = next(m for m in v.outgoing(5.0, S) if m.get_type() == "HEARTBEAT")
    assert not hb.base_mode & mv.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mv.MAV_STATE_STANDBY
    assert acks(cmd(v, mv.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))[0][1] == mv.MAV_RESULT_ACCEPTED
    assert v.armed


def test_modes() -> None:
    v = make_vehicle()
    out = cmd(v, mv.MAV_CMD_DO_SET_MODE, mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_GUIDED)
    assert acks(out) == [(mv.MAV_CMD_DO_SET_MODE, mv.MAV_RESULT_ACCEPTED)]
    assert v.mode == MODE_GUIDED
    assert any("GUIDED" in s for s in statustexts(out))
    hb = next(m for m in v.outgoing(1.0, S) if m.get_type() == "HEARTBEAT")
    assert hb.custom_mode == MODE_GUIDED and hb.base_mode & mv.MAV_MODE_FLAG_GUIDED_ENABLED
    for bad in (10, 3.5, 1e9):   # AUTO (not implemented), not an integer, nonsense
        assert acks(cmd(v, mv.MAV_CMD_DO_SET_MODE, 1, bad))[0][1] == mv.MAV_RESULT_DENIED
    # Legacy SET_MODE is acknowledged as DO_SET_MODE.
    out = send(v, GCS.set_mode_encode(SYSID, mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FBWB))
    assert acks(out) == [(mv.MAV_CMD_DO_SET_MODE, mv.MAV_RESULT_ACCEPTED)]
    assert v.mode == MODE_FBWB
    # PX4's packed OFFBOARD is GUIDED; so is a base-mode-only GUIDED request.
    cmd(v, mv.MAV_CMD_DO_SET_MODE, 1, PX4_OFFBOARD_PACKED)
    assert v.mode == MODE_GUIDED
    cmd(v, mv.MAV_CMD_DO_SET_MODE, 1, MODE_FBWB)
    cmd(v, mv.MAV_CMD_DO_SET_MODE, mv.MAV_MODE_FLAG_GUIDED_ENABLED)
    assert v.mode == MODE_GUIDED


def test_command_int_is_handled_like_command_long() -> None:
    v = make_vehicle()
    out = send(v, GCS.command_int_encode(SYSID, 1, 0, mv.MAV_CMD_DO_SET_MODE, 0, 0,
                                         1, MODE_GUIDED, 0, 0, 0, 0, 0.0))
    assert acks(out) == [(mv.MAV_CMD_DO_SET_MODE, mv.MAV_RESULT_ACCEPTED)]
    out = send(v, GCS.command_int_encode(SYSID, 1, 0, 31337, 0, 0, 0, 0, 0, 0, 0, 0, 0.0))
    assert acks(out) == [(31337, mv.MAV_RESULT_UNSUPPORTED)]


def test_request_message_and_capabilities() -> None:
    v = make_vehicle()
    out = cmd(v, mv.MAV_CMD_REQUEST_MESSAGE, mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert [m.get_type() for m in out][:2] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    av = out[1]
    assert av.capabilities & mv.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & mv.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert av.uid == SYSID
    out = cmd(v, mv.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert [m.get_type() for m in out][:2] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    out = cmd(v, mv.MAV_CMD_REQUEST_MESSAGE, mv.MAVLINK_MSG_ID_HOME_POSITION)
    home = next(m for m in out if m.get_type() == "HOME_POSITION")
    assert home.latitude == 470000000 and home.longitude == 80000000
    assert acks(cmd(v, mv.MAV_CMD_REQUEST_MESSAGE, 999))[0][1] == mv.MAV_RESULT_DENIED


def test_change_speed() -> None:
    v = make_vehicle()
    out = cmd(v, mv.MAV_CMD_DO_CHANGE_SPEED, mv.SPEED_TYPE_AIRSPEED, 40.0, -1)
    assert acks(out)[0][1] == mv.MAV_RESULT_ACCEPTED
    assert v.speed_target_mps == pytest.approx(40.0 * S.eas_to_tas)
    cmd(v, mv.MAV_CMD_DO_CHANGE_SPEED, mv.SPEED_TYPE_GROUNDSPEED, 45.0, -1)
    assert v.speed_target_mps == pytest.approx(45.0)
    for bad in (10.0, 90.0):
        out = cmd(v, mv.MAV_CMD_DO_CHANGE_SPEED, mv.SPEED_TYPE_AIRSPEED, bad, -1)
        assert acks(out)[0][1] == mv.MAV_RESULT_DENIED
    assert acks(cmd(v, mv.MAV_CMD_DO_CHANGE_SPEED, 2, 3.0, -1))[0][1] == mv.MAV_RESULT_DENIED
    cmd(v, mv.MAV_CMD_DO_CHANGE_SPEED, 0, -2.0, -1)
    assert v.speed_target_mps == 50.0


def attitude_msg(roll: float, pitch: float, thrust: float | None = 0.6, mask: int = 7,
                 target: int = SYSID) -> Any:
    q = wire.quaternion_from_euler(roll, pitch, 0.3)
    if thrust is None:
        mask |= 64
        thrust = 0.0
    return GCS.set_attitude_target_encode(0, target, 1, mask, q, 0, 0, 0, thrust)


def velocity_msg(vn: float, ve: float, vd: float, yaw_rate: float | None = None,
                 frame: int = mv.MAV_FRAME_LOCAL_NED, mask: int | None = None) -> Any:
    if mask is None:
        mask = 7 | 448 | 1024 | (2048 if yaw_rate is None else 0)
    return GCS.set_position_target_local_ned_encode(0, SYSID, 1, frame, mask, 0, 0, 0, vn, ve,
                                                    vd, 0, 0, 0, 0, yaw_rate or 0.0)


def guided(v: Vehicle, t: float = 0.0) -> None:
    cmd(v, mv.MAV_CMD_DO_SET_MODE, 1, MODE_GUIDED, t=t)
    assert v.mode == MODE_GUIDED


def test_setpoints_are_ignored_outside_guided() -> None:
    v = make_vehicle()
    send(v, attitude_msg(0.4, 0.05))
    assert v.counters.setpoints_ignored == 1
    t = v.control_target(0.1, S)
    assert t.roll_rad == 0.0 and t.airspeed_mps is not None   # still holding


def test_attitude_setpoint() -> None:
    v = make_vehicle()
    guided(v)
    send(v, attitude_msg(0.4, 0.05, 0.6), t=0.1)
    t = v.control_target(0.2, S)
    assert t.roll_rad == pytest.approx(0.4) and t.pitch_rad == pytest.approx(0.05)
    assert t.throttle == pytest.approx(0.6)
    send(v, attitude_msg(-0.2, 0.0, None), t=0.3)
    t = v.control_target(0.3, S)
    assert t.throttle is None and t.airspeed_mps == pytest.approx(50.0)
    # Body rates only: rejected, and the last good setpoint stays.
    send(v, attitude_msg(0.0, 0.0, 0.5, mask=128), t=0.4)
    assert v.counters.setpoints_rejected == 1
    assert v.control_target(0.4, S).roll_rad == pytest.approx(-0.2)
    bad = GCS.set_attitude_target_encode(0, SYSID, 1, 7, (0.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.5)
    send(v, bad, t=0.5)
    assert v.counters.setpoints_rejected == 2
    # Another system's setpoint is not for us.
    send(v, attitude_msg(0.9, 0.0, target=SYSID + 1), t=0.6)
    assert v.control_target(0.6, S).roll_rad == pytest.approx(-0.2)


def test_velocity_setpoint() -> None:
    v = make_vehicle()
    guided(v)
    send(v, velocity_msg(0.0, 45.0, -45.0 * math.tan(math.radians(4))), t=0.1)
    t = v.control_target(0.1, S)               # flying north, asked to go east: turn right
    assert t.roll_rad > 0.3
    assert t.gamma_rad == pytest.approx(math.radians(4))
    assert t.airspeed_mps == pytest.approx(45.0 / math.cos(math.radians(4)))
    # Same course: no bank, but a yaw-rate feed-forward banks for that turn rate.
    send(v, velocity_msg(50.0, 0.0, 0.0, yaw_rate=0.1), t=0.2)
    t = v.control_target(0.2, S)
    assert math.tan(t.roll_rad) == pytest.approx(50.0 * 0.1 / 9.80665)
    # Body frame: forward + right is rotated by the heading (here north).
    send(v, velocity_msg(0.0, 40.0, 0.0, frame=mv.MAV_FRAME_BODY_FRD), t=0.3)
    assert v.control_target(0.3, S).roll_rad > 0.3
    n = v.counters.setpoints_rejected
    send(v, velocity_msg(1.0, 2.0, 3.0, mask=0), t=0.4)           # position + accel
    send(v, velocity_msg(1.0, 2.0, 3.0, mask=7 | 56 | 448), t=0.4)   # velocity ignored
    send(v, velocity_msg(1.0, 2.0, 3.0, frame=mv.MAV_FRAME_GLOBAL), t=0.4)
    send(v, velocity_msg(math.nan, 2.0, 3.0), t=0.4)
    assert v.counters.setpoints_rejected == n + 4


def statustexts(out: list[Any]) -> list[str]:
    return [m.text.decode() if isinstance(m.text, bytes) else m.text
            for m in out if m.get_type() == "STATUSTEXT"]


def test_failsafe_after_one_second_and_resume() -> None:
    v = make_vehicle()
    guided(v)
    send(v, attitude_msg(0.4, 0.05), t=1.0)
    assert v.control_target(1.95, S).roll_rad == pytest.approx(0.4)
    assert not v.failsafe
    climbing = state(alt_m=1234.0, airspeed_mps=48.0)
    t = v.control_target(2.05, climbing)
    assert v.failsafe and v.counters.failsafe_entries == 1
    assert t.roll_rad == 0.0 and t.airspeed_mps == pytest.approx(48.0)
    assert t.gamma_rad == pytest.approx(0.0, abs=1e-9)       # holds 1234 m
    out = v.outgoing(2.05, S)
    assert any(s.startswith("Failsafe") for s in statustexts(out))
    out = v.outgoing(3.0, S)
    sys_status = next(m for m in out if m.get_type() == "SYS_STATUS")
    assert not sys_status.onboard_control_sensors_health & FAILSAFE_HEALTH_BIT
    assert sys_status.errors_count1 == 1
    hb = next(m for m in out if m.get_type() == "HEARTBEAT")
    assert hb.system_status == mv.MAV_STATE_CRITICAL
    # Setpoints return: resume.
    send(v, attitude_msg(-0.3, 0.0), t=3.1)
    assert v.control_target(3.1, S).roll_rad == pytest.approx(-0.3)
    assert not v.failsafe
    out = v.outgoing(3.2, S)
    assert any("cleared" in s for s in statustexts(out))
    sys_status = next(m for m in v.outgoing(4.0, S) if m.get_type() == "SYS_STATUS")
    assert sys_status.onboard_control_sensors_health & FAILSAFE_HEALTH_BIT


def test_failsafe_without_any_setpoint_after_entering_guided() -> None:
    v = make_vehicle()
    guided(v, t=10.0)
    v.control_target(10.9, S)
    assert not v.failsafe
    v.control_target(11.1, S)
    assert v.failsafe


def test_link_lost_and_regained() -> None:
    v = make_vehicle(link_timeout_s=3.0)
    v.control_target(100.0, S)
    assert not v.link_lost                                  # never heard: nothing to lose
    send(v, GCS.heartbeat_encode(6, 8, 0, 0, 4, 3), t=100.0)
    v.control_target(102.9, S)
    assert not v.link_lost
    v.control_target(103.1, S)
    assert v.link_lost
    assert "Link lost" in statustexts(v.outgoing(103.1, S))
    out = send(v, GCS.heartbeat_encode(6, 8, 0, 0, 4, 3), t=104.0)
    assert not v.link_lost and "Link regained" in statustexts(out)


def test_params_and_missions_answer() -> None:
    v = make_vehicle()
    out = send(v, GCS.param_request_list_encode(SYSID, 1))
    names = [m.param_id for m in out if m.get_type() == "PARAM_VALUE"]
    assert "SYSID_THISMAV" in names and len(names) == out[0].param_count
    out = send(v, GCS.param_set_encode(SYSID, 1, b"SYSID_THISMAV", 42.0,
                                       mv.MAV_PARAM_TYPE_REAL32))
    assert out[0].param_value == float(SYSID)                # read-only: unchanged
    out = send(v, GCS.param_request_read_encode(SYSID, 1, b"RDV_BANK_MAX_DEG", -1))
    assert out[0].param_value == pytest.approx(45.0)
    out = send(v, GCS.mission_request_list_encode(SYSID, 1))
    assert out[0].get_type() == "MISSION_COUNT" and out[0].count == 0


def test_local_position_is_relative_to_the_origin() -> None:
    v = make_vehicle()
    s = state(lat_rad=math.radians(47.001), alt_m=900.0)
    lp = next(m for m in v.outgoing(0.0, s) if m.get_type() == "LOCAL_POSITION_NED")
    assert lp.x == pytest.approx(111.2, abs=0.5) and lp.y == pytest.approx(0.0, abs=0.01)
    assert lp.z == pytest.approx(-900.0, abs=0.01)
    gp = [m for m in v.outgoing(0.0, s) if m.get_type() == "GLOBAL_POSITION_INT"]
    assert gp == []                                        # not due again at t = 0
    gp = next(m for m in v.outgoing(0.1, s) if m.get_type() == "GLOBAL_POSITION_INT")
    assert gp.lat == 470010000 and gp.alt == 900000 and gp.relative_alt == 900000
    assert gp.vx == 5000 and gp.hdg == 0


def test_ftp_requests_are_nacked() -> None:
    import struct

    v = make_vehicle()
    req = struct.pack("<HBBBBBBI", 41, 3, 4, 13, 0, 0, 0, 0) + b"@PARAM/param.pck"
    v.handle(wire_msg(GCS.file_transfer_protocol_encode(0, SYSID, 1,
                                                        list(req.ljust(251, b"\0")))), 0.0, S)
    out = v.replies()
    assert len(out) == 1 and out[0].get_type() == "FILE_TRANSFER_PROTOCOL"
    seq, session, opcode, size, req_opcode = struct.unpack("<HBBBB", bytes(out[0].payload[:6]))
    assert (seq, session, opcode, size, req_opcode) == (42, 3, 129, 1, 4)
    assert out[0].payload[12] == 10                      # FileNotFound
    assert (out[0].target_system, out[0].target_component) == (255, 190)


@pytest.mark.parametrize("name", ["HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT",
                                  "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION",
                                  "VFR_HUD", "GPS_RAW_INT", "EXTENDED_SYS_STATE",
                                  "HOME_POSITION", "AUTOPILOT_VERSION"])
def test_every_streamable_message_can_be_requested(name: str) -> None:
    v = make_vehicle()
    v.outgoing(0.0, S)
    out = cmd(v, mv.MAV_CMD_REQUEST_MESSAGE, getattr(mv, f"MAVLINK_MSG_ID_{name}"), t=0.01)
    assert acks(out) == [(mv.MAV_CMD_REQUEST_MESSAGE, mv.MAV_RESULT_ACCEPTED)]
    got = [m for m in out if m.get_type() == name]
    assert len(got) == 1
    got[0].pack(mv.MAVLink(_Null(), SYSID, 1))              # encodes on the wire


def test_attitude_quaternion_matches_attitude() -> None:
    v = make_vehicle()
    s = state(roll_rad=0.3, pitch_rad=-0.1, yaw_rad=2.0)
    v.handle(wire_msg(GCS.command_long_encode(SYSID, 1, mv.MAV_CMD_REQUEST_MESSAGE, 0,
                                              mv.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                                              0, 0, 0, 0, 0, 0)), 0.0, s)
    q = next(m for m in v.replies() if m.get_type() == "ATTITUDE_QUATERNION")
    assert wire.euler_from_quaternion(q.q1, q.q2, q.q3, q.q4) == pytest.approx((0.3, -0.1, 2.0))
