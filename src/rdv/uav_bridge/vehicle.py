"""The MAVLink vehicle: what the bridge says and how it answers. No sockets, no physics.

:class:`Vehicle` turns received MAVLink messages into replies and flight targets, and the
aircraft state into telemetry. The bridge loop (:mod:`rdv.uav_bridge.bridge`) feeds it
messages from a :class:`rdv.mavlink.io.MavEndpoint` and sends what it returns.
Times are the bridge's sim time in seconds.

Identity: HEARTBEAT from system id = agent id, component 1 (MAV_COMP_ID_AUTOPILOT1), as
MAV_TYPE_FIXED_WING with MAV_AUTOPILOT_ARDUPILOTMEGA, and ArduPlane's mode numbers in
``custom_mode``. Two modes exist:

* **FBWB (6)** — the start mode: wings level, holding the altitude and airspeed it was
  entered at (ArduPlane's FBWB with centred sticks).
* **GUIDED (15)** — follows SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED from a
  companion or ground station. PX4-style clients may also ask for OFFBOARD: custom main
  mode 6 with sub mode 0 packed as in PX4 (393216) is accepted as GUIDED.

The aircraft starts in the air, **armed**. Disarming in flight is refused
(MAV_RESULT_DENIED) unless forced (param2 = 21196, as ArduPilot and PX4 do); a forced
disarm closes the throttle and the aircraft glides wings level. Arming again restores it.

Setpoints (accepted only when armed and in GUIDED; otherwise counted and ignored):

* **SET_ATTITUDE_TARGET**: the quaternion's roll is the bank target and its pitch the
  pitch-attitude target (yaw is ignored: a fixed wing's heading follows its bank);
  ``thrust`` is the throttle 0..1, or, with ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE, the
  autothrottle holds the target airspeed (set by MAV_CMD_DO_CHANGE_SPEED). Body-rate
  setpoints (ATTITUDE_IGNORE set) are rejected.
* **SET_POSITION_TARGET_LOCAL_NED** with velocity only (frames LOCAL_NED,
  LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED, BODY_FRD): the velocity vector sets the
  course (atan2(v_E, v_N)), the flight-path angle (atan2(−v_D, |v_H|)) and the true
  airspeed (|v|, still air); ``yaw_rate``, if not ignored, is a turn-rate feed-forward.
  Position and acceleration setpoints are rejected; ``yaw`` is ignored.

Failsafe: in GUIDED, when no accepted setpoint has arrived for ``setpoint_timeout_s``
(1 s), or the link is lost (nothing heard for ``link_timeout_s``), the vehicle holds wings
level at the altitude and airspeed it had then. It reports this with STATUSTEXT, with
HEARTBEAT.system_status = MAV_STATE_CRITICAL, and in SYS_STATUS by clearing the health
bit MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL (the external guidance path is not being
followed). It resumes on the next accepted setpoint.

SYS_STATUS counters: ``errors_comm`` = packets dropped by the endpoint (all causes),
``drop_rate_comm`` = their share in centi-percent, ``errors_count1`` = failsafe entries,
``errors_count2`` = packets refused by signing (unsigned or bad signature),
``errors_count3`` = garbage (undecodable or truncated), ``errors_count4`` = rejected
setpoints.

Commands (COMMAND_LONG and COMMAND_INT, each answered by COMMAND_ACK): ARM_DISARM,
DO_SET_MODE, DO_CHANGE_SPEED, SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
REQUEST_AUTOPILOT_CAPABILITIES. Unknown commands → MAV_RESULT_UNSUPPORTED; bad parameters
(unknown mode, message id, non-finite values, speeds outside the envelope) →
MAV_RESULT_DENIED. The legacy SET_MODE message is answered with a COMMAND_ACK for
DO_SET_MODE, as ArduPilot does.

Also answered, so that ground stations settle: PARAM_REQUEST_LIST / _READ / PARAM_SET (a
few read-only parameters; a PARAM_SET gets the unchanged value back, which is how the
parameter protocol refuses), MISSION_REQUEST_LIST (zero items) and MISSION_COUNT
(MAV_MISSION_UNSUPPORTED); MAVLink FTP requests get a NAK (no files), so clients fall back
to the parameter protocol. REQUEST_DATA_STREAM is ignored: rates are set per message.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Any, ClassVar

from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import (
    ACCELERATION_IGNORE,
    ATTITUDE_IGNORE,
    FAILSAFE_HEALTH_BIT,
    FORCE_DISARM_MAGIC,
    MODE_FBWB,
    MODE_GUIDED,
    MODE_NAMES,
    POSITION_IGNORE,
    PX4_OFFBOARD_PACKED,
    THROTTLE_IGNORE,
    VELOCITY_IGNORE,
    YAW_RATE_IGNORE,
)
from rdv.uav_bridge.inner_loops import (
    Envelope,
    altitude_hold_gamma,
    clamp,
    course_hold_bank,
    speed_limits_mps,
)
from rdv.uav_bridge.state import AircraftState, FlightTarget

__all__ = ["Vehicle", "VehicleConfig", "VehicleCounters"]

FIRMWARE_VERSION = (0, 1, 0)
FTP_OP_ACK, FTP_OP_NAK, FTP_ERR_FILE_NOT_FOUND = 128, 129, 10

_LOCAL_FRAMES = (mv.MAV_FRAME_LOCAL_NED, mv.MAV_FRAME_LOCAL_OFFSET_NED)
_BODY_FRAMES = (mv.MAV_FRAME_BODY_NED, mv.MAV_FRAME_BODY_OFFSET_NED, mv.MAV_FRAME_BODY_FRD)

_SENSORS = (mv.MAV_SYS_STATUS_SENSOR_3D_GYRO | mv.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mv.MAV_SYS_STATUS_SENSOR_3D_MAG | mv.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mv.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE | mv.MAV_SYS_STATUS_SENSOR_GPS
            | mv.MAV_SYS_STATUS_AHRS)
_CONTROLS = (mv.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
             | mv.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
             | mv.MAV_SYS_STATUS_SENSOR_YAW_POSITION
             | mv.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
             | mv.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
             | mv.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The vehicle's MAVLink identity and timeouts (seconds of sim time)."""

    system_id: int
    origin: GeodeticPoint                # local NED origin (LOCAL_POSITION_NED, HOME)
    cruise_airspeed_mps: float           # initial airspeed target, true airspeed
    component_id: int = 1
    setpoint_timeout_s: float = 1.0
    link_timeout_s: float = 3.0
    default_rate_hz: float = 10.0
    min_interval_s: float = 1.0 / 120.0  # fastest stream: once per flight-model step


@dataclass(slots=True)
class VehicleCounters:
    setpoints_accepted: int = 0
    setpoints_ignored: int = 0      # not armed, or not in GUIDED
    setpoints_rejected: int = 0     # unsupported type mask / frame, or bad values
    commands_accepted: int = 0
    commands_denied: int = 0
    commands_unsupported: int = 0
    failsafe_entries: int = 0
    handler_errors: int = 0
    ignored_messages: int = 0


@dataclass(slots=True)
class _Setpoint:
    kind: str                       # "attitude" | "velocity"
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    throttle: float | None = None
    v_north_mps: float = 0.0
    v_east_mps: float = 0.0
    v_down_mps: float = 0.0
    turn_rate_rps: float = 0.0


@dataclass(slots=True)
class _Streams:
    interval_s: dict[int, float | None] = field(default_factory=dict)
    next_due_s: dict[int, float] = field(default_factory=dict)


class Vehicle:
    """MAVLink semantics of the bridge (see the module docstring).

    ``mav`` is the pymavlink ``MAVLink`` object of the endpoint, used only to *encode*
    messages (``mav.heartbeat_encode(...)``).
    """

    STREAM_DEFAULTS_HZ: ClassVar[dict[int, float | None]] = {
        mv.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mv.MAVLINK_MSG_ID_SYS_STATUS: None,           # None: the default rate
        mv.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: None,
        mv.MAVLINK_MSG_ID_LOCAL_POSITION_NED: None,
        mv.MAVLINK_MSG_ID_ATTITUDE: None,
        mv.MAVLINK_MSG_ID_VFR_HUD: None,
        mv.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
        mv.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        mv.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.0,   # 0: off until asked for
        mv.MAVLINK_MSG_ID_HOME_POSITION: 0.0,
        mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 0.0,
    }

    def __init__(self, cfg: VehicleConfig, mav: Any, envelope: Envelope,
                 state: AircraftState) -> None:
        self.cfg = cfg
        self._mav = mav
        self.envelope = envelope
        self.counters = VehicleCounters()
        self.link_counters: Any = None     # the endpoint's LinkCounters, for SYS_STATUS
        self.armed = True
        self.mode = MODE_FBWB
        self.failsafe = False
        self.link_lost = False
        self._heard_once = False
        self._last_rx_s = -math.inf
        self._setpoint: _Setpoint | None = None
        self._last_setpoint_s = -math.inf
        self._mode_entered_s = 0.0
        self.speed_target_mps = cfg.cruise_airspeed_mps
        self._hold_alt_m = state.alt_m
        self._hold_speed_mps = state.airspeed_mps
        self._outbox: list[Any] = []
        self._streams = _Streams()
        self._handlers = {
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_COUNT": self._on_mission_count,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
        }
        for msg_id, hz in self.STREAM_DEFAULTS_HZ.items():
            rate = cfg.default_rate_hz if hz is None else hz
            self._streams.interval_s[msg_id] = 1.0 / rate if rate > 0 else None
            self._streams.next_due_s[msg_id] = 0.0
        self._params = self._param_table()

    # ================================================================== input

    def handle(self, msg: Any, now_s: float, state: AircraftState) -> None:
        """Digest one received message; replies go to the outbox (see :meth:`outgoing`)."""
        if (msg.get_srcSystem() == self.cfg.system_id
                and msg.get_srcComponent() == self.cfg.component_id):
            return  # our own echo
        self._last_rx_s = now_s
        self._heard_once = True
        if self.link_lost:
            self.link_lost = False
            self._statustext(mv.MAV_SEVERITY_NOTICE, "Link regained")
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            if msg.get_type() != "HEARTBEAT":
                self.counters.ignored_messages += 1
            return
        try:
            handler(msg, now_s, state)
        except Exception as err:  # a bad message must never stop the vehicle
            self.counters.handler_errors += 1
            self._statustext(mv.MAV_SEVERITY_ERROR, f"bad {msg.get_type()}: {err}"[:50])

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.cfg.system_id):
            return False
        return target_component is None or target_component in (0, self.cfg.component_id)

    # ------------------------------------------------------------------ commands

    def _on_command_long(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        self._command(m.command, params, m, now_s, state)

    def _on_command_int(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        params = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        self._command(m.command, params, m, now_s, state)

    def _command(self, command: int, p: tuple[float, ...], m: Any, now_s: float,
                 state: AircraftState) -> None:
        handlers = {
            mv.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mv.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mv.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            mv.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mv.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            mv.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mv.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
        }
        h = handlers.get(command)
        if h is None:
            self._ack(command, mv.MAV_RESULT_UNSUPPORTED, m)
            return
        # Params 1-4 must be finite for every command handled here (NaN means "unused"
        # for some commands in the spec, but none of ours use that convention).
        if not all(math.isfinite(x) for x in p[:4]):
            self._ack(command, mv.MAV_RESULT_DENIED, m)
            return
        result, after = h(p, now_s, state)
        self._ack(command, result, m)
        for reply in after:
            self._outbox.append(reply)

    def _ack(self, command: int, result: int, m: Any) -> None:
        c = self.counters
        if result == mv.MAV_RESULT_ACCEPTED:
            c.commands_accepted += 1
        elif result == mv.MAV_RESULT_UNSUPPORTED:
            c.commands_unsupported += 1
        else:
            c.commands_denied += 1
        self._outbox.append(self._mav.command_ack_encode(
            command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _cmd_arm_disarm(self, p: tuple[float, ...], now_s: float, state: AircraftState
                        ) -> tuple[int, list[Any]]:
        if p[0] == 1.0:
            if not self.armed:
                self.armed = True
                self._enter_hold(now_s, state)
                self._statustext(mv.MAV_SEVERITY_INFO, "Armed")
            return mv.MAV_RESULT_ACCEPTED, []
        if p[0] == 0.0:
            if not self.armed:
                return mv.MAV_RESULT_ACCEPTED, []
            if int(p[1]) != FORCE_DISARM_MAGIC:
                self._statustext(mv.MAV_SEVERITY_WARNING, "Disarm refused: in flight")
                return mv.MAV_RESULT_DENIED, []
            self.armed = False
            self._statustext(mv.MAV_SEVERITY_CRITICAL, "Disarmed in flight: gliding")
            return mv.MAV_RESULT_ACCEPTED, []
        return mv.MAV_RESULT_DENIED, []

    def _mode_from_request(self, base_mode: float, custom_mode: float,
                           custom_sub_mode: float = 0.0) -> int | None:
        if not int(base_mode) & mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            # Base-mode-only request: GUIDED flag → GUIDED; nothing else maps.
            return MODE_GUIDED if int(base_mode) & mv.MAV_MODE_FLAG_GUIDED_ENABLED else None
        cm = int(custom_mode)
        if cm != custom_mode:
            return None
        if cm in MODE_NAMES:
            return cm
        if cm == PX4_OFFBOARD_PACKED:
            return MODE_GUIDED
        return None

    def _cmd_set_mode(self, p: tuple[float, ...], now_s: float, state: AircraftState
                      ) -> tuple[int, list[Any]]:
        mode = self._mode_from_request(p[0], p[1], p[2])
        if mode is None:
            return mv.MAV_RESULT_DENIED, []
        self._set_mode(mode, now_s, state)
        return mv.MAV_RESULT_ACCEPTED, []

    def _set_mode(self, mode: int, now_s: float, state: AircraftState) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self._mode_entered_s = now_s
        self._setpoint = None
        self._last_setpoint_s = -math.inf
        self.failsafe = False
        self._enter_hold(now_s, state)
        self._statustext(mv.MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[mode]}")

    def _cmd_change_speed(self, p: tuple[float, ...], now_s: float, state: AircraftState
                          ) -> tuple[int, list[Any]]:
        speed_type, speed = int(p[0]), p[1]
        if speed in (-1.0,):
            return mv.MAV_RESULT_ACCEPTED, []
        if speed == -2.0:
            self.speed_target_mps = self.cfg.cruise_airspeed_mps
            return mv.MAV_RESULT_ACCEPTED, []
        if speed_type == mv.SPEED_TYPE_AIRSPEED:     # equivalent airspeed, as ArduPlane
            tas = speed * state.eas_to_tas
        elif speed_type == mv.SPEED_TYPE_GROUNDSPEED:  # still air: ground = true airspeed
            tas = speed
        else:
            return mv.MAV_RESULT_DENIED, []
        lo, hi = speed_limits_mps(self.envelope, state.eas_to_tas)
        if not lo - 1e-6 <= tas <= hi + 1e-6:
            self._statustext(mv.MAV_SEVERITY_WARNING,
                             f"Speed {tas:.1f} outside {lo:.1f}..{hi:.1f} m/s TAS")
            return mv.MAV_RESULT_DENIED, []
        self.speed_target_mps = tas
        if self.mode == MODE_FBWB or self.failsafe:
            self._hold_speed_mps = tas
        return mv.MAV_RESULT_ACCEPTED, []

    def _cmd_set_message_interval(self, p: tuple[float, ...], now_s: float,
                                  state: AircraftState) -> tuple[int, list[Any]]:
        msg_id, interval_us = int(p[0]), p[1]
        if msg_id != p[0] or msg_id not in self._streams.interval_s:
            return mv.MAV_RESULT_DENIED, []
        if interval_us == -1.0:
            self._streams.interval_s[msg_id] = None
        elif interval_us == 0.0:
            hz = self.STREAM_DEFAULTS_HZ[msg_id]
            rate = self.cfg.default_rate_hz if hz is None else hz
            self._streams.interval_s[msg_id] = 1.0 / rate if rate > 0 else None
        elif interval_us > 0.0:
            self._streams.interval_s[msg_id] = max(interval_us * 1e-6, self.cfg.min_interval_s)
        else:
            return mv.MAV_RESULT_DENIED, []
        self._streams.next_due_s[msg_id] = now_s
        return mv.MAV_RESULT_ACCEPTED, []

    def _cmd_get_message_interval(self, p: tuple[float, ...], now_s: float,
                                  state: AircraftState) -> tuple[int, list[Any]]:
        msg_id = int(p[0])
        if msg_id != p[0] or msg_id not in self._streams.interval_s:
            return mv.MAV_RESULT_DENIED, []
        iv = self._streams.interval_s[msg_id]
        us = -1 if iv is None else round(iv * 1e6)
        return mv.MAV_RESULT_ACCEPTED, [self._mav.message_interval_encode(msg_id, us)]

    def _cmd_request_message(self, p: tuple[float, ...], now_s: float, state: AircraftState
                             ) -> tuple[int, list[Any]]:
        msg_id = int(p[0])
        if msg_id != p[0]:
            return mv.MAV_RESULT_DENIED, []
        msg = self._encode(msg_id, now_s, state)
        if msg is None:
            return mv.MAV_RESULT_DENIED, []
        return mv.MAV_RESULT_ACCEPTED, [msg]

    def _cmd_request_capabilities(self, p: tuple[float, ...], now_s: float,
                                  state: AircraftState) -> tuple[int, list[Any]]:
        if p[0] != 1.0:
            return mv.MAV_RESULT_DENIED, []
        return mv.MAV_RESULT_ACCEPTED, [self._autopilot_version()]

    def _on_set_mode(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self._for_us(m.target_system):
            return
        mode = self._mode_from_request(float(m.base_mode), float(m.custom_mode))
        result = mv.MAV_RESULT_DENIED
        if mode is not None:
            self._set_mode(mode, now_s, state)
            result = mv.MAV_RESULT_ACCEPTED
        self._ack(mv.MAV_CMD_DO_SET_MODE, result, m)

    # ------------------------------------------------------------------ setpoints

    def _setpoint_gate(self, m: Any) -> bool:
        """True if a setpoint addressed to us may be used now (armed, GUIDED)."""
        if not (self.armed and self.mode == MODE_GUIDED):
            self.counters.setpoints_ignored += 1
            return False
        return True

    def _reject_setpoint(self, why: str) -> None:
        self.counters.setpoints_rejected += 1
        if self.counters.setpoints_rejected in (1, 10, 100, 1000):  # rate-limited
            self._statustext(mv.MAV_SEVERITY_WARNING, f"Setpoint rejected: {why}"[:50])

    def _accept_setpoint(self, sp: _Setpoint, now_s: float) -> None:
        self._setpoint = sp
        self._last_setpoint_s = now_s
        self.counters.setpoints_accepted += 1

    def _on_set_attitude_target(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        if not self._setpoint_gate(m):
            return
        if m.type_mask & ATTITUDE_IGNORE:
            self._reject_setpoint("body rates unsupported")
            return
        try:
            roll, pitch, _yaw = wire.euler_from_quaternion(*m.q)
        except ValueError:
            self._reject_setpoint("bad quaternion")
            return
        throttle = None
        if not m.type_mask & THROTTLE_IGNORE:
            if not math.isfinite(m.thrust):
                self._reject_setpoint("bad thrust")
                return
            throttle = clamp(m.thrust, 0.0, 1.0)
        self._accept_setpoint(_Setpoint("attitude", roll_rad=roll, pitch_rad=pitch,
                                        throttle=throttle), now_s)

    def _on_set_position_target_local_ned(self, m: Any, now_s: float, state: AircraftState
                                          ) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        if not self._setpoint_gate(m):
            return
        mask = m.type_mask
        if mask & VELOCITY_IGNORE:
            self._reject_setpoint("velocity required")
            return
        if (mask & POSITION_IGNORE) != POSITION_IGNORE:
            self._reject_setpoint("position unsupported")
            return
        if (mask & ACCELERATION_IGNORE) != ACCELERATION_IGNORE:
            self._reject_setpoint("acceleration unsupported")
            return
        if not all(math.isfinite(x) for x in (m.vx, m.vy, m.vz)):
            self._reject_setpoint("bad velocity")
            return
        rate = 0.0
        if not mask & YAW_RATE_IGNORE:
            if not math.isfinite(m.yaw_rate):
                self._reject_setpoint("bad yaw rate")
                return
            rate = m.yaw_rate
        if m.coordinate_frame in _LOCAL_FRAMES:
            vn, ve = m.vx, m.vy
        elif m.coordinate_frame in _BODY_FRAMES:
            c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
            vn, ve = c * m.vx - s * m.vy, s * m.vx + c * m.vy
        else:
            self._reject_setpoint(f"frame {m.coordinate_frame} unsupported")
            return
        self._accept_setpoint(_Setpoint("velocity", v_north_mps=vn, v_east_mps=ve,
                                        v_down_mps=m.vz, turn_rate_rps=rate), now_s)

    # ------------------------------------------------------------------ params, missions

    def _param_table(self) -> list[tuple[str, float]]:
        env = self.envelope
        return [
            ("SYSID_THISMAV", float(self.cfg.system_id)),
            ("RDV_SETPT_TMO_S", self.cfg.setpoint_timeout_s),
            ("RDV_LINK_TMO_S", self.cfg.link_timeout_s),
            ("RDV_BANK_MAX_DEG", math.degrees(env.bank_max_rad)),
            ("RDV_ASPD_MIN_EAS", env.min_eas_mps),
            ("RDV_ASPD_MAX_EAS", env.max_eas_mps),
            ("RDV_ASPD_CRUISE", self.cfg.cruise_airspeed_mps),
        ]

    def _param_value(self, index: int) -> Any:
        name, value = self._params[index]
        return self._mav.param_value_encode(name.encode(), value, mv.MAV_PARAM_TYPE_REAL32,
                                            len(self._params), index)

    def _on_param_request_list(self, m: Any, now_s: float, state: AircraftState) -> None:
        if self._for_us(m.target_system, m.target_component):
            self._outbox.extend(self._param_value(i) for i in range(len(self._params)))

    def _param_index(self, param_id: Any, index: int) -> int | None:
        if 0 <= index < len(self._params):
            return index
        name = param_id.decode(errors="replace") if isinstance(param_id, bytes) else param_id
        name = str(name).rstrip("\x00")
        for i, (n, _) in enumerate(self._params):
            if n == name:
                return i
        return None

    def _on_param_request_read(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        i = self._param_index(m.param_id, m.param_index)
        if i is not None:
            self._outbox.append(self._param_value(i))

    def _on_param_set(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self._for_us(m.target_system, m.target_component):
            return
        i = self._param_index(m.param_id, -1)
        if i is not None:   # read-only: echo the unchanged value
            self._outbox.append(self._param_value(i))

    def _on_mission_request_list(self, m: Any, now_s: float, state: AircraftState) -> None:
        if self._for_us(m.target_system, m.target_component):
            self._outbox.append(self._mav.mission_count_encode(
                m.get_srcSystem(), m.get_srcComponent(), 0, getattr(m, "mission_type", 0)))

    def _on_ftp(self, m: Any, now_s: float, state: AircraftState) -> None:
        """MAVLink FTP is not served: NAK every request (FileNotFound), so clients such as
        MAVProxy fall back to the parameter protocol at once instead of timing out."""
        if not self._for_us(m.target_system, m.target_component):
            return
        req = bytes(m.payload[:12]).ljust(12, b"\x00")
        seq, session, opcode, _size, _req, _burst, _pad, _offset = struct.unpack("<HBBBBBBI", req)
        if opcode == FTP_OP_NAK or opcode == FTP_OP_ACK:
            return
        reply = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_OP_NAK, 1, opcode,
                            0, 0, 0) + bytes([FTP_ERR_FILE_NOT_FOUND])
        self._outbox.append(self._mav.file_transfer_protocol_encode(
            0, m.get_srcSystem(), m.get_srcComponent(), list(reply.ljust(251, b"\x00"))))

    def _on_mission_count(self, m: Any, now_s: float, state: AircraftState) -> None:
        if self._for_us(m.target_system, m.target_component):
            self._outbox.append(self._mav.mission_ack_encode(
                m.get_srcSystem(), m.get_srcComponent(), mv.MAV_MISSION_UNSUPPORTED,
                getattr(m, "mission_type", 0)))

    # ================================================================== control

    def _enter_hold(self, now_s: float, state: AircraftState) -> None:
        self._hold_alt_m = state.alt_m
        lo, hi = speed_limits_mps(self.envelope, state.eas_to_tas)
        self._hold_speed_mps = clamp(state.airspeed_mps, lo, hi)

    def _hold_target(self, state: AircraftState) -> FlightTarget:
        return FlightTarget(roll_rad=0.0, gamma_rad=altitude_hold_gamma(self._hold_alt_m, state),
                            airspeed_mps=self._hold_speed_mps)

    def control_target(self, now_s: float, state: AircraftState) -> FlightTarget:
        """The flight target for the next step; updates the failsafe and link state."""
        if (self._heard_once and not self.link_lost
                and now_s - self._last_rx_s > self.cfg.link_timeout_s):
            self.link_lost = True
            self._statustext(mv.MAV_SEVERITY_CRITICAL, "Link lost")
        if not self.armed:
            # Engine at idle: wings level, trade height for the hold airspeed.
            lo, _ = speed_limits_mps(self.envelope, state.eas_to_tas)
            err = state.airspeed_mps - max(self._hold_speed_mps, lo)
            gamma = clamp(math.radians(-6.0) + 0.02 * err, self.envelope.gamma_min_rad, 0.0)
            return FlightTarget(roll_rad=0.0, gamma_rad=gamma, throttle=0.0)
        if self.mode != MODE_GUIDED:
            return self._hold_target(state)
        since = now_s - max(self._last_setpoint_s, self._mode_entered_s)
        stale = since > self.cfg.setpoint_timeout_s or self.link_lost
        if stale:
            if not self.failsafe:
                self.failsafe = True
                self.counters.failsafe_entries += 1
                self._enter_hold(now_s, state)
                why = "link lost" if self.link_lost else \
                    f"no setpoint for {self.cfg.setpoint_timeout_s:g} s"
                self._statustext(mv.MAV_SEVERITY_CRITICAL,
                                 f"Failsafe: {why}, holding level"[:50])
            return self._hold_target(state)
        if self.failsafe:
            self.failsafe = False
            self._statustext(mv.MAV_SEVERITY_NOTICE, "Failsafe cleared: setpoints resumed")
        sp = self._setpoint
        if sp is None:           # GUIDED, no setpoint yet, within the timeout
            return self._hold_target(state)
        if sp.kind == "attitude":
            if sp.throttle is None:
                return FlightTarget(roll_rad=sp.roll_rad, pitch_rad=sp.pitch_rad,
                                    airspeed_mps=self.speed_target_mps)
            return FlightTarget(roll_rad=sp.roll_rad, pitch_rad=sp.pitch_rad,
                                throttle=sp.throttle)
        vh = math.hypot(sp.v_north_mps, sp.v_east_mps)
        course = math.atan2(sp.v_east_mps, sp.v_north_mps) if vh > 0.5 else state.course_rad
        speed = math.sqrt(vh * vh + sp.v_down_mps * sp.v_down_mps)
        gamma = math.atan2(-sp.v_down_mps, vh) if speed > 0.5 else 0.0
        bank = course_hold_bank(course, state, turn_rate_ff_rps=sp.turn_rate_rps)
        return FlightTarget(roll_rad=bank, gamma_rad=gamma, airspeed_mps=speed)

    # ================================================================== output

    def _statustext(self, severity: int, text: str) -> None:
        self._outbox.append(self._mav.statustext_encode(severity, text[:50].encode()))

    def replies(self) -> list[Any]:
        """Replies and STATUSTEXTs queued by :meth:`handle` (sent to the requester)."""
        out, self._outbox = self._outbox, []
        return out

    def outgoing(self, now_s: float, state: AircraftState) -> list[Any]:
        """Replies and STATUSTEXTs queued since the last call, then telemetry now due."""
        out, self._outbox = self._outbox, []
        st = self._streams
        for msg_id, iv in st.interval_s.items():
            if iv is None or now_s < st.next_due_s[msg_id] - 1e-6:   # float slack
                continue
            msg = self._encode(msg_id, now_s, state)
            if msg is not None:
                out.append(msg)
            nxt = st.next_due_s[msg_id] + iv
            st.next_due_s[msg_id] = nxt if nxt > now_s else now_s + iv
        return out

    def _system_status(self) -> int:
        if not self.armed:
            return mv.MAV_STATE_STANDBY
        if self.failsafe:
            return mv.MAV_STATE_CRITICAL
        return mv.MAV_STATE_ACTIVE

    def base_mode(self) -> int:
        flags = mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mv.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == MODE_GUIDED:
            flags |= mv.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            flags |= mv.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def _encode(self, msg_id: int, now_s: float, s: AircraftState) -> Any | None:
        """Encode one message of the given id, or None if the vehicle has no such message."""
        mav = self._mav
        t_ms = int(now_s * 1000.0) & 0xFFFFFFFF
        if msg_id == mv.MAVLINK_MSG_ID_HEARTBEAT:
            return mav.heartbeat_encode(mv.MAV_TYPE_FIXED_WING, mv.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                        self.base_mode(), self.mode, self._system_status(), 3)
        if msg_id == mv.MAVLINK_MSG_ID_SYS_STATUS:
            return self._sys_status()
        if msg_id == mv.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return mav.global_position_int_encode(
                t_ms, wire.deg_e7(s.lat_rad), wire.deg_e7(s.lon_rad), wire.mm_int32(s.alt_m),
                wire.mm_int32(s.alt_m - self.cfg.origin.alt_m), wire.cm_s_int16(s.v_north_mps),
                wire.cm_s_int16(s.v_east_mps), wire.cm_s_int16(s.v_down_mps),
                wire.cdeg_heading(s.yaw_rad))
        if msg_id == mv.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            n, e, d = geodetic_to_ned(s.lat_rad, s.lon_rad, s.alt_m, self.cfg.origin)
            return mav.local_position_ned_encode(t_ms, n, e, d, s.v_north_mps, s.v_east_mps,
                                                 s.v_down_mps)
        if msg_id == mv.MAVLINK_MSG_ID_ATTITUDE:
            return mav.attitude_encode(t_ms, s.roll_rad, s.pitch_rad, s.yaw_rad, s.roll_rate_rps,
                                       s.pitch_rate_rps, s.yaw_rate_rps)
        if msg_id == mv.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q = wire.quaternion_from_euler(s.roll_rad, s.pitch_rad, s.yaw_rad)
            return mav.attitude_quaternion_encode(t_ms, *q, s.roll_rate_rps, s.pitch_rate_rps,
                                                  s.yaw_rate_rps)
        if msg_id == mv.MAVLINK_MSG_ID_VFR_HUD:
            return mav.vfr_hud_encode(s.eas_mps, s.groundspeed_mps,
                                      wire.heading_deg_int(s.yaw_rad),
                                      round(clamp(s.throttle, 0.0, 1.0) * 100.0), s.alt_m,
                                      s.climb_rate_mps)
        if msg_id == mv.MAVLINK_MSG_ID_GPS_RAW_INT:
            return mav.gps_raw_int_encode(
                int(now_s * 1e6), mv.GPS_FIX_TYPE_3D_FIX, wire.deg_e7(s.lat_rad),
                wire.deg_e7(s.lon_rad), wire.mm_int32(s.alt_m), 80, 120,
                min(round(s.groundspeed_mps * 100.0), wire.UINT16_MAX - 1),
                wire.cdeg_heading(s.course_rad), 12)
        if msg_id == mv.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(mv.MAV_VTOL_STATE_UNDEFINED,
                                                 mv.MAV_LANDED_STATE_IN_AIR)
        if msg_id == mv.MAVLINK_MSG_ID_HOME_POSITION:
            o = self.cfg.origin
            return mav.home_position_encode(wire.deg_e7(o.lat_rad), wire.deg_e7(o.lon_rad),
                                            wire.mm_int32(o.alt_m), 0.0, 0.0, 0.0,
                                            (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0,
                                            int(now_s * 1e6))
        if msg_id == mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version()
        return None

    def _sys_status(self) -> Any:
        enabled = _SENSORS | (_CONTROLS if self.armed else 0)
        # Health: 1 = no error. There is no geofence, so it is never breached (ground
        # stations such as MAVProxy read a clear GEOFENCE health bit as a breach).
        health = _SENSORS | _CONTROLS | mv.MAV_SYS_STATUS_GEOFENCE
        if self.failsafe:
            health &= ~FAILSAFE_HEALTH_BIT
        lc = self.link_counters
        dropped = lc.dropped if lc is not None else 0
        total = (lc.messages + dropped) if lc is not None else 0
        drop_rate = round(10000.0 * dropped / total) if total else 0
        c = self.counters
        u16 = wire.UINT16_MAX
        return self._mav.sys_status_encode(
            _SENSORS | _CONTROLS, enabled, health, 0, u16, -1, -1,
            min(drop_rate, 10000), min(dropped, u16),
            min(c.failsafe_entries, u16),
            min(lc.unsigned_rejected + lc.bad_signature if lc is not None else 0, u16),
            min(lc.bad_data + lc.truncated if lc is not None else 0, u16),
            min(c.setpoints_rejected, u16))

    def _autopilot_version(self) -> Any:
        mav = self._mav
        caps = (mv.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mv.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mv.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mv.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mv.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        major, minor, patch = FIRMWARE_VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mv.FIRMWARE_VERSION_TYPE_DEV
        # flight_custom_version is a git hash in ArduPilot/PX4 (MAVSDK decodes it as one):
        # none here, so zeros.
        return mav.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                            0, 0, self.cfg.system_id)
