"""The ArduPlane personality: what `rdv uav-bridge --autopilot arduplane` does with each
message and command, as ArduPlane 4.6 does for a companion computer and a ground station.

Source: ArduPilot master 90700977c5 (4.7.0-dev, July 2025), cited below as
``file: function``; where the Plane-4.6 fork point (master 9cbf7250c1, Nov 2024, the
commit that moved master to 4.7.0-dev) answers differently, the bridge does what 4.6
does, cited ``@4.6``. Every behaviour, its source and what the bridge does instead when
it cannot (it has no RC, terrain, fence, mission store or logs) is in the table of
``src/rdv/uav_bridge/README.md``. No ArduPilot code is copied; the rules are read from it.

Modes (``ArduPlane/mode.h: Mode::Number``; HEARTBEAT.custom_mode is the number):

* **FBWB (6)**: centred sticks (the bridge has no RC): wings level, the altitude at entry,
  AIRSPEED_CRUISE (``mode_fbwb.cpp``, ``navigation.cpp: Plane::update_fbwb_speed_height``).
* **CRUISE (7)**: as FBWB, and 0.5 s after entry (wings level, moving forward) it locks
  the ground course and tracks that line (``mode_cruise.cpp: ModeCruise::navigate``).
* **LOITER (12)**: circles the position at entry, at its altitude, radius |WP_LOITER_RAD|,
  clockwise unless WP_LOITER_RAD < 0 (``commands_logic.cpp: Plane::do_loiter_at_location``).
* **CIRCLE (1)**: a fixed bank of ROLL_LIMIT_DEG/3 to the right, altitude at entry, no
  navigation (``mode_circle.cpp: ModeCircle::update``).
* **RTL (11)**: to home at RTL_ALTITUDE above it (−1: the current altitude), then loiter
  at |RTL_RADIUS| (its sign the direction), or WP_LOITER_RAD if 0
  (``commands_logic.cpp: Plane::do_RTL``, ``altitude.cpp: Plane::get_RTL_altitude_cm``,
  ``mode_rtl.cpp: ModeRTL::navigate``).
* **AUTO (10)**: there is no mission, so it goes straight to RTL with "Mission complete,
  changing mode to RTL" (``AP_Mission.cpp: AP_Mission::start``,
  ``commands_logic.cpp: Plane::exit_mission_callback``).
* **GUIDED (15)**: loiters the guided waypoint (where GUIDED was entered, then each
  DO_REPOSITION / MISSION_ITEM current=2), flying straight to it first; radius from
  DO_REPOSITION param3 (else WP_LOITER_RAD); the latched targets never time out
  (``mode_guided.cpp: ModeGuided::navigate``, ``navigation.cpp: Plane::update_loiter``).
  SET_ATTITUDE_TARGET roll / pitch / throttle override each axis for 3 s
  (``mode_guided.cpp: ModeGuided::update``: hard-coded 3000 ms in 4.5, 4.6 and this
  master); GUIDED_CHANGE_SPEED / ALTITUDE / HEADING hold until the next mode change.

The other mode numbers ArduPlane has (MANUAL, STABILIZE, FBWA, ACRO, TRAINING, AUTOTUNE,
TAKEOFF, THERMAL, Q-modes...) need RC sticks or hardware the bridge lacks: they are
refused with MAV_RESULT_FAILED and "Flight mode change failed", as ArduPlane answers a
mode whose entry fails (``system.cpp: Plane::set_mode``); an unknown number gets
FAILED and "No such mode N" (``AP_Vehicle.cpp: AP_Vehicle::notify_no_such_mode``).

Navigation is :mod:`rdv.uav_bridge.navigation` (vector-field orbit and line following);
altitude and airspeed are the inner loops' altitude hold and autothrottle, standing in for
TECS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import (
    ARDUPLANE_MODES,
    FORCE_DISARM_MAGIC,
    MODE_AUTO,
    MODE_CIRCLE,
    MODE_CRUISE,
    MODE_FBWB,
    MODE_GUIDED,
    MODE_LOITER,
    MODE_RTL,
)
from rdv.uav_bridge.inner_loops import altitude_hold_gamma, clamp, speed_limits_mps
from rdv.uav_bridge.navigation import NavGains, flat_ne_m, heading_bank, line_bank, orbit_bank
from rdv.uav_bridge.state import AircraftState, FlightTarget
from rdv.uav_bridge.vehicle import Param, Vehicle, VehicleConfig

__all__ = ["ATTITUDE_TIMEOUT_S", "FLOWN_MODES", "ArduPlane"]

FLOWN_MODES = frozenset({MODE_CIRCLE, MODE_FBWB, MODE_CRUISE, MODE_AUTO, MODE_RTL,
                         MODE_LOITER, MODE_GUIDED})
_GUIDED_FAMILY = frozenset({MODE_AUTO, MODE_RTL, MODE_LOITER, MODE_GUIDED, MODE_CIRCLE})

ATTITUDE_TIMEOUT_S = 3.0            # mode_guided.cpp: ModeGuided::update, 3000 ms
CRUISE_LOCK_DELAY_S = 0.5           # mode_cruise.cpp: ModeCruise::navigate
GPS_GND_CRS_MIN_SPD_MPS = 1.0       # config.h (ArduPlane): GPS_GND_CRS_MIN_SPD
FIRMWARE_VERSION = (4, 6, 0)
_DEFAULT_LOITER_RADIUS_M = 60       # config.h: LOITER_RADIUS_DEFAULT (|WP_LOITER_RAD| ≤ 1)

# REQUEST_DATA_STREAM groups → the messages of each that the bridge has
# (GCS_MAVLink_Parameters.cpp: the STREAM_*_msgs tables).
_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mv.MAV_DATA_STREAM_EXTENDED_STATUS: (mv.MAVLINK_MSG_ID_SYS_STATUS,
                                         mv.MAVLINK_MSG_ID_GPS_RAW_INT),
    mv.MAV_DATA_STREAM_POSITION: (mv.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                  mv.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mv.MAV_DATA_STREAM_EXTRA1: (mv.MAVLINK_MSG_ID_ATTITUDE,),
    mv.MAV_DATA_STREAM_EXTRA2: (mv.MAVLINK_MSG_ID_VFR_HUD,),
}

# Frames of a location (GCS_Common.cpp: mavlink_coordinate_frame_to_location_alt_frame).
_ABSOLUTE_FRAMES = (mv.MAV_FRAME_GLOBAL, mv.MAV_FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (mv.MAV_FRAME_GLOBAL_RELATIVE_ALT, mv.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_TERRAIN_FRAMES = (mv.MAV_FRAME_GLOBAL_TERRAIN_ALT, mv.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
_LOCATION_ALT_MAX_M = 83_000.0      # AP_Common/Location.h: LOCATION_ALT_MAX_M

# SET_POSITION_TARGET_* type_mask bits (common.xml POSITION_TARGET_TYPEMASK)
_PT_X, _PT_Y, _PT_Z = 1, 2, 4
_PT_VEL = 8 | 16 | 32
_PT_ACC = 64 | 128 | 256
_PT_YAW, _PT_YAW_RATE = 1024, 2048

# Commands sent as COMMAND_LONG that carry a location but have no default frame
# (GCS_Common.cpp: command_long_stores_location / mav_frame_for_command_long).
_INT_ONLY_COMMANDS = (mv.MAV_CMD_DO_REPOSITION,)


@dataclass(slots=True)
class _Guided:
    """ArduPlane's ``guided_state`` and ModeGuided's radius, reset on every mode entry."""

    radius_m: float = 0.0                      # ModeGuided::active_radius_m (0: WP_LOITER_RAD)
    forced_roll_rad: float = 0.0
    forced_pitch_rad: float = 0.0
    forced_throttle: float = 0.0               # 0..1
    roll_t: float = -math.inf
    pitch_t: float = -math.inf
    throttle_t: float = -math.inf
    speed_target_eas: float | None = None      # GUIDED_CHANGE_SPEED
    speed_accel_mps2: float = 0.0
    speed_eas: float | None = None             # the slewed airspeed target
    alt_target_m: float | None = None          # GUIDED_CHANGE_ALTITUDE (absolute)
    alt_rate_mps: float = 0.0
    alt_m: float | None = None                 # the slewed altitude target
    heading_rad: float | None = None           # GUIDED_CHANGE_HEADING
    heading_is_course: bool = False
    heading_accel_mps2: float = 0.0


class ArduPlane(Vehicle):
    """The ArduPlane personality (see the module docstring)."""

    NAME: ClassVar[str] = "arduplane"
    # ArduPlane's default SRn_* rates are 1 Hz for every group; HEARTBEAT 1 Hz
    # (GCS_MAVLink_Parameters.cpp: var_info). Others only on request.
    STREAM_DEFAULTS_HZ: ClassVar[dict[int, float | None]] = {
        mv.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mv.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        mv.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0,
        mv.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
        mv.MAVLINK_MSG_ID_ATTITUDE: 1.0,
        mv.MAVLINK_MSG_ID_VFR_HUD: 1.0,
        mv.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        mv.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.0,
        mv.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.0,
        mv.MAVLINK_MSG_ID_HOME_POSITION: 0.0,
        mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 0.0,
    }

    def __init__(self, cfg: VehicleConfig, mav: Any, envelope: Any, state: AircraftState,
                 *, nav: NavGains | None = None) -> None:
        self._cruise_tas = cfg.cruise_airspeed_mps
        self._eas_to_tas0 = state.eas_to_tas
        super().__init__(cfg, mav, envelope, state)
        self.nav = nav or NavGains()
        self.mode = MODE_FBWB
        # Home: set at the first 3D fix (Plane.cpp: Plane::update_GPS_10Hz), i.e. where
        # the bridge starts, and again at every arming (AP_Arming_Plane.cpp: arm).
        self._home: GeodeticPoint | None = GeodeticPoint(state.lat_rad, state.lon_rad,
                                                         state.alt_m)
        self.next_wp = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        self.next_wp_ccw = False
        self.loiter_dir_ccw = False                 # Plane::loiter.direction (radius > 1)
        self.target_alt_m = state.alt_m
        self.new_airspeed_eas: float | None = None  # DO_CHANGE_SPEED, reset on mode entry
        self.guided = _Guided()
        self._cruise_lock: tuple[float, float, float] | None = None
        self._mode_entered_s = 0.0
        self._hold_speed_eas = self.param("AIRSPEED_CRUISE")
        self._gcs_seen_s: float | None = None
        self._last_t = 0.0
        self._forced_was_fresh = False
        self.guided_timeouts = 0
        self._pending_rtl = False
        self.handlers.update({
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_set_position_target_global_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "MISSION_ITEM_INT": self._on_mission_item,
            "MISSION_ITEM": self._on_mission_item,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_REQUEST_INT": self._on_mission_request,
            "MISSION_REQUEST": self._on_mission_request,
            "MISSION_COUNT": self._on_mission_count,
            "MISSION_CLEAR_ALL": self._on_mission_clear_all,
            "MISSION_ACK": self._on_mission_ack,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "TIMESYNC": self._on_timesync,
        })
        self._commands = {
            mv.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mv.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mv.MAV_CMD_DO_CHANGE_SPEED: self._cmd_do_change_speed,
            mv.MAV_CMD_DO_REPOSITION: self._cmd_do_reposition,
            mv.MAV_CMD_GUIDED_CHANGE_SPEED: self._cmd_guided_change_speed,
            mv.MAV_CMD_GUIDED_CHANGE_ALTITUDE: self._cmd_guided_change_altitude,
            mv.MAV_CMD_GUIDED_CHANGE_HEADING: self._cmd_guided_change_heading,
            mv.MAV_CMD_NAV_LOITER_UNLIM: self._cmd_nav_loiter_unlim,
            mv.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._cmd_nav_return_to_launch,
            mv.MAV_CMD_MISSION_START: self._cmd_mission_start,
            mv.MAV_CMD_DO_SET_HOME: self._cmd_do_set_home,
            mv.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home_position,
            mv.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mv.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mv.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            mv.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
        }

    # ================================================================== parameters

    def make_params(self) -> list[Param]:
        """ArduPlane's names and types (4.6: ``Parameters.cpp`` var_info,
        ``AP_FixedWing.h``) for what the bridge has; airspeeds are EAS in m/s. The
        airframe's envelope bounds AIRSPEED_MIN/MAX, so they are read-only here."""
        env = self.envelope
        i8, i16, f32 = mv.MAV_PARAM_TYPE_INT8, mv.MAV_PARAM_TYPE_INT16, mv.MAV_PARAM_TYPE_REAL32
        cruise_eas = self._cruise_tas / self._eas_to_tas0
        lo, hi = math.ceil(env.min_eas_mps), math.floor(env.max_eas_mps)
        return [
            Param("SYSID_THISMAV", i16, float(self.cfg.system_id)),
            Param("SYSID_MYGCS", i16, 255.0, True, 1, 255),
            Param("AIRSPEED_CRUISE", f32, round(cruise_eas, 2), True, lo, hi),
            Param("AIRSPEED_MIN", i16, float(lo)),
            Param("AIRSPEED_MAX", i16, float(hi)),
            Param("WP_LOITER_RAD", i16, 400.0, True, -32767, 32767),
            Param("RTL_RADIUS", i16, 0.0, True, -32767, 32767),
            Param("RTL_ALTITUDE", f32, 100.0, True, -1, 10000),
            Param("ROLL_LIMIT_DEG", f32, round(math.degrees(env.bank_max_rad), 2)),
            Param("PTCH_LIM_MAX_DEG", f32, round(math.degrees(env.pitch_max_rad), 2)),
            Param("PTCH_LIM_MIN_DEG", f32, round(math.degrees(env.pitch_min_rad), 2)),
            Param("TRIM_THROTTLE", i8, 45.0, True, 0, 100),
            Param("STICK_MIXING", i8, 1.0),
            Param("FS_GCS_ENABL", i8, 0.0, True, 0, 3),
            Param("FS_LONG_ACTN", i8, 0.0, True, 0, 1),
            Param("FS_LONG_TIMEOUT", f32, 5.0, True, 1, 300),
        ]

    # ================================================================== identity

    def home(self) -> GeodeticPoint | None:
        return self._home

    def base_mode(self) -> int:
        """``GCS_MAVLink_Plane.cpp: GCS_MAVLINK_Plane::base_mode``: CUSTOM_MODE_ENABLED,
        STABILIZE (every mode here), GUIDED for the navigating modes, MANUAL_INPUT with
        STICK_MIXING ≠ 0, SAFETY_ARMED when armed; never AUTO_ENABLED."""
        flags = mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mv.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in _GUIDED_FAMILY:
            flags |= mv.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.param("STICK_MIXING") != 0:
            flags |= mv.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            flags |= mv.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def system_status(self) -> int:
        """CRITICAL while a failsafe is active, else ACTIVE (it is flying)
        (``GCS_MAVLink_Plane.cpp: GCS_MAVLINK_Plane::vehicle_system_status``)."""
        return mv.MAV_STATE_CRITICAL if self.failsafe else mv.MAV_STATE_ACTIVE

    def heartbeat(self) -> Any:
        return self._mav.heartbeat_encode(mv.MAV_TYPE_FIXED_WING,
                                          mv.MAV_AUTOPILOT_ARDUPILOTMEGA, self.base_mode(),
                                          self.mode, self.system_status(), 3)

    CAPABILITIES: ClassVar[int] = (
        mv.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mv.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | mv.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mv.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mv.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | mv.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | mv.MAV_PROTOCOL_CAPABILITY_MAVLINK2)

    def autopilot_version(self) -> Any:
        """``GCS_MAVLink_Plane.cpp: GCS_MAVLINK_Plane::capabilities`` | ``GCS_Common.cpp:
        GCS_MAVLINK::capabilities``, less what the bridge lacks (compass calibration,
        FTP, fence, rally, terrain); version 4.6.0 official."""
        major, minor, patch = FIRMWARE_VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mv.FIRMWARE_VERSION_TYPE_OFFICIAL
        return self._mav.autopilot_version_encode(self.CAPABILITIES, sw, 0, 0, 0, [0] * 8,
                                                  [0] * 8, [0] * 8, 0, 0, self.cfg.system_id)

    # ================================================================== messages

    def _on_heartbeat(self, m: Any, now_s: float, state: AircraftState) -> None:
        """A HEARTBEAT from SYSID_MYGCS keeps the GCS failsafe away
        (``GCS_Common.cpp: GCS_MAVLINK::handle_heartbeat``)."""
        if m.get_srcSystem() == int(self.param("SYSID_MYGCS")):
            self._gcs_seen_s = now_s

    def _on_command_long(self, m: Any, now_s: float, state: AircraftState) -> None:
        """COMMAND_LONG is run as COMMAND_INT with frame GLOBAL_RELATIVE_ALT and z =
        param7; location commands with no default frame get UNSUPPORTED
        (``GCS_Common.cpp: GCS_MAVLINK::try_command_long_as_command_int``)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        if m.command in _INT_ONLY_COMMANDS:
            self.ack(m.command, mv.MAV_RESULT_UNSUPPORTED, m)
            return
        self._command(m.command, (m.param1, m.param2, m.param3, m.param4), m.param5,
                      m.param6, m.param7, mv.MAV_FRAME_GLOBAL_RELATIVE_ALT, m, now_s, state)

    def _on_command_int(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self.for_us(m.target_system, m.target_component):
            return
        self._command(m.command, (m.param1, m.param2, m.param3, m.param4), m.x, m.y, m.z,
                      m.frame, m, now_s, state)

    def _command(self, command: int, p: tuple[float, ...], x: float, y: float, z: float,
                 frame: int, m: Any, now_s: float, state: AircraftState) -> None:
        handler = self._commands.get(command)
        if handler is None:   # GCS_Common.cpp: handle_command_int_packet's default
            self.ack(command, mv.MAV_RESULT_UNSUPPORTED, m)
            return
        mark = len(self._outbox)
        result = handler(p, x, y, z, frame, m, now_s, state)
        # The COMMAND_ACK goes out first, what the command asked for on the next cycle
        # (GCS_Common.cpp: handle_command_request_message).
        after = self._outbox[mark:]
        del self._outbox[mark:]
        self.ack(command, result, m)
        self._outbox.extend(after)

    def _on_set_mode(self, m: Any, now_s: float, state: AircraftState) -> None:
        """SET_MODE runs the same mode change, and its result is thrown away: no
        COMMAND_ACK (``GCS_Common.cpp: GCS_MAVLINK::handle_set_mode``)."""
        if self.for_us(m.target_system):
            self._mode_change(float(m.base_mode), float(m.custom_mode), now_s, state)

    # ------------------------------------------------------------------ attitude target

    def _on_set_attitude_target(self, m: Any, now_s: float, state: AircraftState) -> None:
        """``GCS_MAVLink_Plane.cpp: handle_set_attitude_target``: GUIDED only; with the
        type_mask inverted, roll is taken from q if the attitude bit or the roll-rate bit
        says "use" (likewise pitch, yaw); thrust (×100 %) unless THROTTLE_IGNORE. Body
        rates are never flown as rates. The yaw, which ArduPlane feeds to the rudder, is
        not used here (counted)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        if self.mode != MODE_GUIDED:
            self.ignore("SET_ATTITUDE_TARGET")
            return
        use = (m.type_mask ^ 0xFF) & 0xFF
        take_roll = bool(use & 0b10000001)
        take_pitch = bool(use & 0b10000010)
        take_yaw = bool(use & 0b10000100)
        g = self.guided
        if take_roll or take_pitch or take_yaw:
            try:
                roll, pitch, _yaw = wire.euler_from_quaternion(*m.q)
            except ValueError:
                self.ignore("SET_ATTITUDE_TARGET.q")
                take_roll = take_pitch = take_yaw = False
            else:
                if take_roll:
                    g.forced_roll_rad, g.roll_t = roll, now_s
                if take_pitch:
                    g.forced_pitch_rad, g.pitch_t = pitch, now_s
                if take_yaw:
                    self.ignore("SET_ATTITUDE_TARGET.yaw")
        rates = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
        if any(use & bit and r != 0.0 for bit, r in zip((1, 2, 4), rates, strict=True)):
            self.ignore("SET_ATTITUDE_TARGET.body_rates")
        if use & 0b01000000:
            if math.isfinite(m.thrust):
                g.forced_throttle, g.throttle_t = clamp(m.thrust, 0.0, 1.0), now_s
            else:
                self.ignore("SET_ATTITUDE_TARGET.thrust")

    # ------------------------------------------------------------------ position targets

    def _alt_from_frame(self, frame: int, alt_m: float) -> float | None:
        """Absolute altitude of a location altitude in ``frame`` (terrain = above home:
        the bridge's ground is flat at home's altitude), or None for another frame."""
        home = self._home
        if frame in _ABSOLUTE_FRAMES:
            return alt_m
        if frame in _RELATIVE_FRAMES or frame in _TERRAIN_FRAMES:
            return alt_m + (home.alt_m if home is not None else 0.0)
        return None

    def _change_alt_request(self, alt_abs_m: float) -> None:
        """``GCS_MAVLink_Plane.cpp: handle_change_alt_request``: next_WP_loc's altitude, in
        any mode (it shows where the mode navigates to next_WP_loc)."""
        self.next_wp = GeodeticPoint(self.next_wp.lat_rad, self.next_wp.lon_rad, alt_abs_m)
        if self.mode in (MODE_GUIDED, MODE_LOITER, MODE_RTL):
            self.target_alt_m = alt_abs_m

    def _on_set_position_target_global_int(self, m: Any, now_s: float, state: AircraftState
                                           ) -> None:
        """``GCS_MAVLink_Plane.cpp: handle_set_position_target_global_int``: GUIDED only;
        a frame other than global / relative / terrain gets a STATUSTEXT and the message
        is dropped; only the altitude is used (unless Z_IGNORE). Position, velocity,
        acceleration, yaw and yaw rate are ignored (each counted when not masked out).
        4.6's mask test (``& 0b1111111111111011``) used the altitude whenever any other
        bit was set; this follows the corrected rule of 4.7-dev."""
        if not self.for_us(m.target_system, m.target_component):
            return
        if self.mode != MODE_GUIDED:
            self.ignore("SET_POSITION_TARGET_GLOBAL_INT")
            return
        alt = self._alt_from_frame(m.coordinate_frame, m.alt)
        if alt is None:
            self.statustext(mv.MAV_SEVERITY_WARNING,
                            "Invalid coord frame in SET_POSTION_TARGET_GLOBAL_INT")
            self.ignore("SET_POSITION_TARGET_GLOBAL_INT.frame")
            return
        mask = m.type_mask
        if not mask & _PT_Z:
            if math.isfinite(alt):
                self._change_alt_request(alt)
            else:
                self.ignore("SET_POSITION_TARGET_GLOBAL_INT.alt")
        self._ignore_unmasked("SET_POSITION_TARGET_GLOBAL_INT", mask, xy=(m.lat_int, m.lon_int),
                              v=(m.vx, m.vy, m.vz), a=(m.afx, m.afy, m.afz), yaw=m.yaw,
                              yaw_rate=m.yaw_rate)

    def _ignore_unmasked(self, name: str, mask: int, *, xy: tuple[float, float],
                         v: tuple[float, float, float], a: tuple[float, float, float],
                         yaw: float, yaw_rate: float) -> None:
        if (mask & (_PT_X | _PT_Y)) != (_PT_X | _PT_Y) and any(xy):
            self.ignore(f"{name}.position")
        if (mask & _PT_VEL) != _PT_VEL and any(v):
            self.ignore(f"{name}.velocity")
        if (mask & _PT_ACC) != _PT_ACC and any(a):
            self.ignore(f"{name}.acceleration")
        if not mask & _PT_YAW and yaw:
            self.ignore(f"{name}.yaw")
        if not mask & _PT_YAW_RATE and yaw_rate:
            self.ignore(f"{name}.yaw_rate")

    def _on_set_position_target_local_ned(self, m: Any, now_s: float, state: AircraftState
                                          ) -> None:
        """``GCS_MAVLink_Plane.cpp: handle_set_position_target_local_ned``: GUIDED and
        MAV_FRAME_LOCAL_OFFSET_NED only (else silently dropped); ``type_mask`` is not
        read at all; next_WP_loc.alt += −z (a relative climb per message, which
        accumulates) with STATUSTEXT "Change alt to %.1f" (above home). x, y, velocity,
        acceleration, yaw and yaw rate are never used (each counted when non-zero)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        name = "SET_POSITION_TARGET_LOCAL_NED"
        if self.mode != MODE_GUIDED:
            self.ignore(name)
            return
        if m.coordinate_frame != mv.MAV_FRAME_LOCAL_OFFSET_NED:
            self.ignore(f"{name}.frame")
            return
        if math.isfinite(m.z):
            self._change_alt_request(self.next_wp.alt_m - m.z)
            home_alt = self._home.alt_m if self._home is not None else 0.0
            self.statustext(mv.MAV_SEVERITY_INFO,
                            f"Change alt to {self.next_wp.alt_m - home_alt:.1f}")
        if m.type_mask:
            self.ignore(f"{name}.type_mask")
        self._ignore_unmasked(name, 0, xy=(m.x, m.y), v=(m.vx, m.vy, m.vz),
                              a=(m.afx, m.afy, m.afz), yaw=m.yaw, yaw_rate=m.yaw_rate)

    # ------------------------------------------------------------------ missions

    def _mission_ack(self, m: Any, result: int, mission_type: int = 0) -> None:
        self.reply(self._mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                result, mission_type))

    def _on_mission_item(self, m: Any, now_s: float, state: AircraftState) -> None:
        """``GCS_Common.cpp: GCS_MAVLINK::handle_mission_item``: current = 2 is a guided
        fly-to (``ModeGuided::handle_guided_request``: MISSION_ACCEPTED in GUIDED,
        MISSION_ERROR in any other mode, never a mode change, the guided radius kept);
        current = 3 changes the altitude only, in any mode (MISSION_ACCEPTED). Frames:
        global, relative, terrain, else MAV_MISSION_UNSUPPORTED_FRAME. Any other item
        while no upload is under way: MAV_MISSION_ERROR."""
        if not self.for_us(m.target_system, m.target_component):
            return
        mission_type = getattr(m, "mission_type", 0)
        if mission_type != mv.MAV_MISSION_TYPE_MISSION or m.current not in (2, 3):
            self._mission_ack(m, mv.MAV_MISSION_ERROR, mission_type)
            return
        alt = self._alt_from_frame(m.frame, m.z)
        if alt is None:
            self._mission_ack(m, mv.MAV_MISSION_UNSUPPORTED_FRAME)
            return
        if m.get_type() == "MISSION_ITEM_INT":
            lat, lon = wire.from_deg_e7(m.x), wire.from_deg_e7(m.y)
        else:
            lat, lon = math.radians(m.x), math.radians(m.y)
        if not (math.isfinite(alt) and math.isfinite(lat) and math.isfinite(lon)
                and abs(lat) <= math.pi / 2 and abs(lon) <= math.pi):
            self._mission_ack(m, mv.MAV_MISSION_INVALID)
            return
        if m.current == 3:
            self._change_alt_request(alt)
            self._mission_ack(m, mv.MAV_MISSION_ACCEPTED)
            return
        if self.mode != MODE_GUIDED:
            self._mission_ack(m, mv.MAV_MISSION_ERROR)
            return
        # NAV_LOITER_* with param3 < 0 loiters counter-clockwise (AP_Mission.cpp:
        # mavlink_int_to_mission_cmd).
        ccw = m.command in (mv.MAV_CMD_NAV_LOITER_UNLIM, mv.MAV_CMD_NAV_LOITER_TIME,
                            mv.MAV_CMD_NAV_LOITER_TURNS) and m.param3 < 0
        self._set_guided_wp(GeodeticPoint(lat, lon, alt), ccw)
        self._mission_ack(m, mv.MAV_MISSION_ACCEPTED)

    def _home_item(self, m: Any, seq: int, as_int: bool) -> Any:
        h = self._home
        assert h is not None
        args = (m.get_srcSystem(), m.get_srcComponent(), seq, mv.MAV_FRAME_GLOBAL,
                mv.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0)
        if as_int:
            return self._mav.mission_item_int_encode(*args, wire.deg_e7(h.lat_rad),
                                                     wire.deg_e7(h.lon_rad), h.alt_m, 0)
        return self._mav.mission_item_encode(*args, math.degrees(h.lat_rad),
                                             math.degrees(h.lon_rad), h.alt_m, 0)

    def _on_mission_request_list(self, m: Any, now_s: float, state: AircraftState) -> None:
        """MISSION_COUNT: item 0 of a mission is home, so with no mission the count is 1
        once home is set (``MissionItemProtocol.cpp: handle_mission_request_list``,
        ``AP_Mission.cpp: write_home_to_storage``); fence and rally: 0."""
        if not self.for_us(m.target_system, m.target_component):
            return
        mission_type = getattr(m, "mission_type", 0)
        count = int(self._home is not None) if mission_type == mv.MAV_MISSION_TYPE_MISSION else 0
        self.reply(self._mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                  count, mission_type))

    def _on_mission_request(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self.for_us(m.target_system, m.target_component):
            return
        mission_type = getattr(m, "mission_type", 0)
        if mission_type != mv.MAV_MISSION_TYPE_MISSION or m.seq != 0 or self._home is None:
            self._mission_ack(m, mv.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        self.reply(self._home_item(m, 0, m.get_type() == "MISSION_REQUEST_INT"))

    def _on_mission_count(self, m: Any, now_s: float, state: AircraftState) -> None:
        """An upload: ArduPlane stores missions; the bridge has no mission store and
        refuses with MAV_MISSION_DENIED (see the README's table)."""
        if self.for_us(m.target_system, m.target_component):
            self._mission_ack(m, mv.MAV_MISSION_DENIED, getattr(m, "mission_type", 0))

    def _on_mission_clear_all(self, m: Any, now_s: float, state: AircraftState) -> None:
        if self.for_us(m.target_system, m.target_component):
            self._mission_ack(m, mv.MAV_MISSION_ACCEPTED, getattr(m, "mission_type", 0))

    def _on_mission_ack(self, m: Any, now_s: float, state: AircraftState) -> None:
        """The end of a download: nothing to do."""

    # ------------------------------------------------------------------ streams, time

    def _on_request_data_stream(self, m: Any, now_s: float, state: AircraftState) -> None:
        """``GCS_Param.cpp: GCS_MAVLINK::handle_request_data_stream``: a group's rate in Hz
        (start_stop 0: off); MAV_DATA_STREAM_ALL sets every group. Groups whose messages
        the bridge does not have (RAW_SENSORS, RC_CHANNELS, EXTRA3...) change nothing."""
        if not self.for_us(m.target_system, m.target_component):
            return
        hz = float(m.req_message_rate) if m.start_stop else 0.0
        groups = (list(_STREAM_GROUPS) if m.req_stream_id == mv.MAV_DATA_STREAM_ALL
                  else [m.req_stream_id])
        for group in groups:
            for msg_id in _STREAM_GROUPS.get(group, ()):
                self.set_stream_interval(msg_id, 1.0 / hz if hz > 0 else None, now_s)

    def _on_timesync(self, m: Any, now_s: float, state: AircraftState) -> None:
        """A request (tc1 = 0) is answered with tc1 = the vehicle's time in ns and ts1
        echoed; a reply to a request of ours is not expected (``GCS_Common.cpp:
        GCS_MAVLINK::handle_timesync``)."""
        if m.tc1 == 0:
            self.reply(self._mav.timesync_encode(int(now_s * 1e9), m.ts1))

    # ================================================================== commands

    def _cmd_arm_disarm(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Common.cpp: handle_command_component_arm_disarm``, ``AP_Arming_Plane.cpp``:
        param1 1 arms (home is reset to here, "Throttle armed"); 0 disarms, refused
        (FAILED) while flying unless param2 = 21196; anything else UNSUPPORTED."""
        if p[0] == 1.0:
            if not self.armed:
                self.armed = True
                self._home = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
                self.statustext(mv.MAV_SEVERITY_INFO, "Throttle armed")
            return mv.MAV_RESULT_ACCEPTED
        if p[0] == 0.0:
            if not self.armed:
                return mv.MAV_RESULT_ACCEPTED
            if int(p[1]) != FORCE_DISARM_MAGIC:
                return mv.MAV_RESULT_FAILED          # is_flying(): no GCS disarm
            self.armed = False
            self.statustext(mv.MAV_SEVERITY_INFO, "Throttle disarmed")
            return mv.MAV_RESULT_ACCEPTED
        return mv.MAV_RESULT_UNSUPPORTED

    def _cmd_set_mode(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Common.cpp: handle_command_do_set_mode`` (param1 base mode, param2 custom)."""
        return self._mode_change(p[0], p[1], now_s, state)

    def _mode_change(self, base_mode: float, custom_mode: float, now_s: float,
                     state: AircraftState) -> int:
        """``GCS_Common.cpp: GCS_MAVLINK::_set_mode_common``: the custom flag must be set
        (else DENIED); an unknown number: FAILED + "No such mode N"; a mode whose entry
        fails (here: one the bridge cannot fly): FAILED + "Flight mode change failed"."""
        custom_flag = mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not math.isfinite(base_mode) or not int(base_mode) & custom_flag:
            return mv.MAV_RESULT_DENIED
        if not math.isfinite(custom_mode) or custom_mode != int(custom_mode):
            return mv.MAV_RESULT_FAILED
        number = int(custom_mode)
        if number not in ARDUPLANE_MODES:
            self.statustext(mv.MAV_SEVERITY_WARNING, f"No such mode {number}")
            return mv.MAV_RESULT_FAILED
        if number not in FLOWN_MODES:
            self.statustext(mv.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return mv.MAV_RESULT_FAILED
        self.set_mode(number, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def set_mode(self, number: int, now_s: float, state: AircraftState) -> None:
        """``system.cpp: Plane::set_mode`` (the same mode: nothing) and ``mode.cpp:
        Mode::enter``: forced attitude, guided overrides and DO_CHANGE_SPEED cleared,
        then the new mode's entry."""
        if number == self.mode:
            return
        self.mode = number
        self._mode_entered_s = now_s
        self.guided = _Guided()
        self.new_airspeed_eas = None
        self._cruise_lock = None
        self._forced_was_fresh = False
        here = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        self.target_alt_m = state.alt_m
        if number == MODE_GUIDED:              # mode_guided.cpp: ModeGuided::_enter
            self._set_guided_wp(here, False)
        elif number == MODE_LOITER:            # Plane::do_loiter_at_location
            self.next_wp, self.next_wp_ccw = here, self.param("WP_LOITER_RAD") < 0
        elif number == MODE_AUTO:              # no mission: complete → RTL
            self.statustext(mv.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL")
            self.mode = MODE_RTL
            self._enter_rtl(state)
        elif number == MODE_RTL:
            self._enter_rtl(state)
        # the HEARTBEAT is sent at once on a mode change (system.cpp: Plane::set_mode)
        self.reply(self.heartbeat())

    def _enter_rtl(self, state: AircraftState) -> None:
        """``commands_logic.cpp: Plane::do_RTL``: home at RTL_ALTITUDE above it."""
        home = self._home or GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        rtl_alt = self.param("RTL_ALTITUDE")
        alt = state.alt_m if rtl_alt < 0 else home.alt_m + rtl_alt
        self.next_wp = GeodeticPoint(home.lat_rad, home.lon_rad, alt)
        self.next_wp_ccw = False
        self.target_alt_m = alt

    def _set_guided_wp(self, wp: GeodeticPoint, ccw: bool) -> None:
        """``commands.cpp: Plane::set_guided_WP``: the new next_WP_loc, flown directly."""
        self.next_wp, self.next_wp_ccw = wp, ccw
        self.target_alt_m = wp.alt_m

    def _cmd_nav_loiter_unlim(self, p, x, y, z, frame, m, now_s, state) -> int:
        """LOITER, always ACCEPTED at this commit (``GCS_MAVLink_Plane.cpp:
        handle_command_int_packet``)."""
        self.set_mode(MODE_LOITER, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_nav_return_to_launch(self, p, x, y, z, frame, m, now_s, state) -> int:
        self.set_mode(MODE_RTL, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_mission_start(self, p, x, y, z, frame, m, now_s, state) -> int:
        """AUTO (here: straight to RTL, no mission); param1 or param2 ≠ 0: DENIED."""
        if p[0] != 0.0 or p[1] != 0.0:
            return mv.MAV_RESULT_DENIED
        self.set_mode(MODE_AUTO, now_s, state)
        return mv.MAV_RESULT_ACCEPTED

    def _location(self, x: float, y: float, z: float, frame: int, integer: bool
                  ) -> GeodeticPoint | None:
        """``GCS_Common.cpp: location_from_command_t`` and ``check_latlng``; None → DENIED
        (bad lat/lon, lat = lon = 0 "use current", another frame, NaN or huge z)."""
        if integer:
            if not (abs(x) <= 900_000_000 and abs(y) <= 1_800_000_000):
                return None
            lat, lon = wire.from_deg_e7(int(x)), wire.from_deg_e7(int(y))
            zero = int(x) == 0 and int(y) == 0
        else:
            if not (math.isfinite(x) and math.isfinite(y) and abs(x) <= 90 and abs(y) <= 180):
                return None
            lat, lon, zero = math.radians(x), math.radians(y), x == 0 and y == 0
        if zero or not math.isfinite(z) or abs(z) > _LOCATION_ALT_MAX_M:
            return None
        alt = self._alt_from_frame(frame, z)
        if alt is None:
            return None
        return GeodeticPoint(lat, lon, alt)

    def _cmd_do_reposition(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_MAVLink_Plane.cpp: handle_command_int_do_reposition`` (COMMAND_INT only):
        a bad location is DENIED; param4 NaN or 0 means clockwise, any other value
        counter-clockwise (the sign of param3 is **not** used); with
        MAV_DO_REPOSITION_FLAGS_CHANGE_MODE in param2, or already in GUIDED: GUIDED, the
        heading override cleared, the point loaded, and a radius param3 > 0 (NaN or ≤ 0
        keeps the current one); ACCEPTED. Otherwise FAILED. param1 (ground speed) is
        never read (counted when set)."""
        loc = self._location(x, y, z, frame, integer=True)
        if loc is None:
            return mv.MAV_RESULT_DENIED
        ccw = not (math.isnan(p[3]) or p[3] == 0.0)
        change_mode = math.isfinite(p[1]) and int(p[1]) & mv.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if not (change_mode or self.mode == MODE_GUIDED):
            return mv.MAV_RESULT_FAILED
        if math.isfinite(p[0]) and p[0] not in (0.0, -1.0):
            self.ignore("DO_REPOSITION.param1")
        self.set_mode(MODE_GUIDED, now_s, state)
        self.guided.heading_rad = None
        self._set_guided_wp(loc, ccw)
        if not math.isnan(p[2]) and p[2] > 0.0:   # ModeGuided::set_radius_and_direction
            self.guided.radius_m = min(abs(p[2]), 65535.0)
            self.loiter_dir_ccw = ccw
        return mv.MAV_RESULT_ACCEPTED

    def _airspeed_bounds(self) -> tuple[float, float]:
        return self.param("AIRSPEED_MIN"), self.param("AIRSPEED_MAX")

    def _cmd_do_change_speed(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_MAVLink_Plane.cpp: handle_command_DO_CHANGE_SPEED`` → ``commands_logic.cpp:
        Plane::do_change_speed``: FAILED unless GUIDED or AUTO; airspeed (type 0): −2 the
        default, within AIRSPEED_MIN..MAX the new target ("Set airspeed %u m/s");
        ground speed (type 1): sets MIN_GROUNDSPEED (ACCEPTED; the bridge does not model a
        minimum ground speed: counted); otherwise param3 0 < % ≤ 100 sets TRIM_THROTTLE;
        else FAILED."""
        if self.mode not in (MODE_GUIDED, MODE_AUTO):
            return mv.MAV_RESULT_FAILED
        kind, speed, throttle = p[0], p[1], p[2]
        lo, hi = self._airspeed_bounds()
        if kind == mv.SPEED_TYPE_AIRSPEED:
            if speed == -2.0:
                self.new_airspeed_eas = None
                return mv.MAV_RESULT_ACCEPTED
            if lo <= speed <= hi:
                self.new_airspeed_eas = speed
                self.statustext(mv.MAV_SEVERITY_INFO, f"Set airspeed {int(speed)} m/s")
                return mv.MAV_RESULT_ACCEPTED
        elif kind == mv.SPEED_TYPE_GROUNDSPEED and math.isfinite(speed):
            self.statustext(mv.MAV_SEVERITY_INFO, f"Set groundspeed {int(speed)}")
            self.ignore("DO_CHANGE_SPEED.groundspeed")
            return mv.MAV_RESULT_ACCEPTED
        if 0.0 < throttle <= 100.0:
            self.statustext(mv.MAV_SEVERITY_INFO, f"Set throttle {int(throttle)}")
            self.params[self._param_by_name["TRIM_THROTTLE"]].value = float(int(throttle))
            return mv.MAV_RESULT_ACCEPTED
        return mv.MAV_RESULT_FAILED

    def _cmd_guided_change_speed(self, p, x, y, z, frame, m, now_s, state) -> int:
        """@4.6 ``GCS_Mavlink.cpp: handle_command_int_guided_slew_commands``: FAILED
        unless GUIDED; speed type ≠ airspeed, or an airspeed outside AIRSPEED_MIN..MAX:
        DENIED (4.7-dev: FAILED for the range); param3 the acceleration (0: at once)."""
        if self.mode != MODE_GUIDED:
            return mv.MAV_RESULT_FAILED
        if not math.isfinite(p[0]) or int(p[0]) != mv.SPEED_TYPE_AIRSPEED:
            return mv.MAV_RESULT_DENIED
        lo, hi = self._airspeed_bounds()
        if not lo <= p[1] <= hi:
            return mv.MAV_RESULT_DENIED
        g = self.guided
        if g.speed_eas is None:
            g.speed_eas = self._airspeed_target_eas()
        g.speed_target_eas = p[1]
        g.speed_accel_mps2 = 1000.0 if p[2] == 0.0 or not math.isfinite(p[2]) else abs(p[2])
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_guided_change_altitude(self, p, x, y, z, frame, m, now_s, state) -> int:
        """@4.6: FAILED unless GUIDED; z = 0 or −1: DENIED; frame global / relative /
        terrain else DENIED; param3 the climb rate (0: at once). While it holds,
        reposition and position-target altitudes are not flown (mode_guided.cpp:
        ModeGuided::update_target_altitude)."""
        if self.mode != MODE_GUIDED:
            return mv.MAV_RESULT_FAILED
        if z in (-1.0, 0.0) or not math.isfinite(z):
            return mv.MAV_RESULT_DENIED
        alt = self._alt_from_frame(frame, z)
        if alt is None:
            return mv.MAV_RESULT_DENIED
        g = self.guided
        if g.alt_m is None:
            g.alt_m = state.alt_m
        g.alt_target_m = alt
        g.alt_rate_mps = 1000.0 if p[2] == 0.0 or not math.isfinite(p[2]) else abs(p[2])
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_guided_change_heading(self, p, x, y, z, frame, m, now_s, state) -> int:
        """@4.6: FAILED unless GUIDED; heading (param2) outside [0, 360): DENIED; param1
        0 course over ground, 1 heading, else DENIED (4.7-dev: 2 cancels); param3 the
        lateral acceleration limit (≥ 0.05 m/s²)."""
        if self.mode != MODE_GUIDED:
            return mv.MAV_RESULT_FAILED
        if not (math.isfinite(p[1]) and 0.0 <= p[1] < 360.0) or not math.isfinite(p[0]):
            return mv.MAV_RESULT_DENIED
        if int(p[0]) not in (mv.HEADING_TYPE_COURSE_OVER_GROUND, mv.HEADING_TYPE_HEADING):
            return mv.MAV_RESULT_DENIED
        g = self.guided
        g.heading_rad = math.radians(((p[1] + 180.0) % 360.0) - 180.0)
        g.heading_is_course = int(p[0]) == mv.HEADING_TYPE_COURSE_OVER_GROUND
        g.heading_accel_mps2 = max(p[2] if math.isfinite(p[2]) else 0.0, 0.05)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_do_set_home(self, p, x, y, z, frame, m, now_s, state) -> int:
        """param1 = 1: here; else the given location (a bad one DENIED). In RTL the mode
        is re-entered for the new home (``GCS_MAVLink_Plane.cpp:
        handle_command_int_do_set_home``)."""
        if p[0] == 1.0:
            self._home = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        else:
            loc = self._location(x, y, z, mv.MAV_FRAME_GLOBAL if frame in _RELATIVE_FRAMES
                                 and self._home is None else frame,
                                 integer=m.get_type() == "COMMAND_INT")
            if loc is None:
                return mv.MAV_RESULT_DENIED
            self._home = loc
        if self.mode == MODE_RTL:
            self._enter_rtl(state)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_get_home_position(self, p, x, y, z, frame, m, now_s, state) -> int:
        """FAILED without a home; else HOME_POSITION and GPS_GLOBAL_ORIGIN (``GCS_Common.cpp:
        handle_command_get_home_position``)."""
        msg = self.home_position(now_s)
        if msg is None:
            return mv.MAV_RESULT_FAILED
        o = self.cfg.origin
        self.reply(msg)
        self.reply(self._mav.gps_global_origin_encode(wire.deg_e7(o.lat_rad),
                                                      wire.deg_e7(o.lon_rad),
                                                      wire.mm_int32(o.alt_m), int(now_s * 1e6)))
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Common.cpp: handle_command_request_message``: ACCEPTED and the message
        (HOME_POSITION before home: nothing); a message the bridge does not have: FAILED."""
        if not math.isfinite(p[0]) or p[0] != int(p[0]):
            return mv.MAV_RESULT_FAILED
        msg_id = int(p[0])
        if msg_id == mv.MAVLINK_MSG_ID_HOME_POSITION:
            msg = self.home_position(now_s)
            if msg is not None:
                self.reply(msg)
            return mv.MAV_RESULT_ACCEPTED
        msg = self.encode(msg_id, now_s, state)
        if msg is None:
            return mv.MAV_RESULT_FAILED
        self.reply(msg)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_set_message_interval(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``GCS_Common.cpp: handle_command_set_message_interval``: param2 µs (0 the
        default, −1 off, other negatives DENIED, > 60 s → 60 s); a message the bridge
        cannot stream: DENIED; faster than one flight-model step: that step."""
        if not (math.isfinite(p[0]) and math.isfinite(p[1])) or p[0] != int(p[0]):
            return mv.MAV_RESULT_DENIED
        msg_id, interval_us = int(p[0]), p[1]
        if not self.has_stream(msg_id):
            return mv.MAV_RESULT_DENIED
        if interval_us == 0.0:
            self.set_stream_default(msg_id)
            iv = self.stream_interval(msg_id)
            self.set_stream_interval(msg_id, iv, now_s)
        elif interval_us == -1.0:
            self.set_stream_interval(msg_id, None, now_s)
        elif interval_us > 0.0:
            self.set_stream_interval(msg_id, min(interval_us * 1e-6, 60.0), now_s)
        else:
            return mv.MAV_RESULT_DENIED
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_get_message_interval(self, p, x, y, z, frame, m, now_s, state) -> int:
        """MESSAGE_INTERVAL (−1 not streaming); an unknown id: interval 0 and FAILED."""
        msg_id = int(p[0]) if math.isfinite(p[0]) else 0
        if not self.has_stream(msg_id):
            self.reply(self._mav.message_interval_encode(msg_id, 0))
            return mv.MAV_RESULT_FAILED
        iv = self.stream_interval(msg_id)
        self.reply(self._mav.message_interval_encode(msg_id, -1 if iv is None
                                                     else round(iv * 1e6)))
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_request_capabilities(self, p, x, y, z, frame, m, now_s, state) -> int:
        """param1 must be 1, else FAILED (``GCS_Common.cpp:
        handle_command_request_autopilot_capabilities``)."""
        if p[0] != 1.0:
            return mv.MAV_RESULT_FAILED
        self.reply(self.autopilot_version())
        return mv.MAV_RESULT_ACCEPTED

    # ================================================================== flying

    def _airspeed_target_eas(self) -> float:
        """The guided slew (GUIDED_CHANGE_SPEED), else DO_CHANGE_SPEED's, else
        AIRSPEED_CRUISE (``navigation.cpp: Plane::calc_airspeed_errors``)."""
        g = self.guided
        if self.mode == MODE_GUIDED and g.speed_eas is not None:
            return g.speed_eas
        if self.new_airspeed_eas is not None and self.mode in (MODE_GUIDED, MODE_AUTO):
            return self.new_airspeed_eas
        return self.param("AIRSPEED_CRUISE")

    def _loiter(self) -> tuple[float, bool]:
        """(radius m, counter-clockwise) of the current loiter (``Plane::update_loiter``)."""
        wp_rad = self.param("WP_LOITER_RAD")
        default = abs(wp_rad) if abs(wp_rad) > 1 else _DEFAULT_LOITER_RADIUS_M
        if self.mode == MODE_RTL:
            rtl = self.param("RTL_RADIUS")
            if rtl != 0:
                return abs(rtl), rtl < 0
            return default, self.next_wp_ccw or wp_rad < 0
        if self.mode == MODE_GUIDED and self.guided.radius_m > 1:
            return self.guided.radius_m, self.loiter_dir_ccw
        return default, self.next_wp_ccw or wp_rad < 0

    def _slew(self, now_s: float) -> None:
        dt = max(0.0, now_s - self._last_t)
        self._last_t = now_s
        g = self.guided
        if g.speed_target_eas is not None and g.speed_eas is not None:
            step = g.speed_accel_mps2 * dt
            g.speed_eas += clamp(g.speed_target_eas - g.speed_eas, -step, step)
        if g.alt_target_m is not None and g.alt_m is not None:
            step = g.alt_rate_mps * dt
            g.alt_m += clamp(g.alt_target_m - g.alt_m, -step, step)

    def _check_gcs_failsafe(self, now_s: float) -> None:
        """``system.cpp: Plane::check_long_failsafe``: once a GCS heartbeat was seen and
        none came for FS_LONG_TIMEOUT, with FS_GCS_ENABL 1/2 (any mode) or 3 (AUTO only):
        "GCS Failsafe On"; FS_LONG_ACTN 0 continues in GUIDED/AUTO and RTLs otherwise, 1
        RTLs (``events.cpp: Plane::failsafe_long_on_event``); a heartbeat again: "GCS
        Failsafe Off", the mode kept."""
        enabled = int(self.param("FS_GCS_ENABL"))
        if self._gcs_seen_s is None or enabled == 0:
            return
        silent = now_s - self._gcs_seen_s > self.param("FS_LONG_TIMEOUT")
        if silent and not self.failsafe and (enabled != 3 or self.mode == MODE_AUTO):
            self.failsafe = True
            self.counters.failsafe_entries += 1
            self.statustext(mv.MAV_SEVERITY_WARNING,
                            f"GCS Failsafe On: {ARDUPLANE_MODES[self.mode]}")
            action = int(self.param("FS_LONG_ACTN"))
            if action == 1 or (action == 0 and self.mode not in (MODE_GUIDED, MODE_AUTO,
                                                                 MODE_RTL)):
                self._pending_rtl = True
        elif not silent and self.failsafe:
            self.failsafe = False
            self.statustext(mv.MAV_SEVERITY_INFO, "GCS Failsafe Off")

    def control_target(self, now_s: float, state: AircraftState) -> FlightTarget:
        """The flight target for the next step (see the module docstring)."""
        self._check_gcs_failsafe(now_s)
        if self._pending_rtl:
            self._pending_rtl = False
            self.set_mode(MODE_RTL, now_s, state)
        self._slew(now_s)
        lo, hi = speed_limits_mps(self.envelope, state.eas_to_tas)
        if not self.armed:
            # Engine at idle: wings level, trade height for the cruise airspeed.
            err = state.airspeed_mps - max(self.param("AIRSPEED_CRUISE") * state.eas_to_tas, lo)
            gamma = clamp(math.radians(-6.0) + 0.02 * err, self.envelope.gamma_min_rad, 0.0)
            return FlightTarget(roll_rad=0.0, gamma_rad=gamma, throttle=0.0)
        tas = clamp(self._airspeed_target_eas() * state.eas_to_tas, lo, hi)
        mode = self.mode
        if mode == MODE_GUIDED:
            return self._guided_target(now_s, state, tas)
        if mode in (MODE_LOITER, MODE_RTL):
            roll = self._orbit_roll(state)
        elif mode == MODE_CIRCLE:
            roll = math.radians(self.param("ROLL_LIMIT_DEG")) / 3.0
        elif mode == MODE_CRUISE:
            roll = self._cruise_roll(now_s, state)
        else:                                    # FBWB: centred sticks
            roll = 0.0
        return FlightTarget(roll_rad=roll, gamma_rad=altitude_hold_gamma(self.target_alt_m, state),
                            airspeed_mps=tas)

    def _orbit_roll(self, state: AircraftState) -> float:
        radius, ccw = self._loiter()
        wp = self.next_wp
        n, e = flat_ne_m(state.lat_rad, state.lon_rad, wp.lat_rad, wp.lon_rad)
        return orbit_bank(n, e, radius, not ccw, state, self.nav)

    def _cruise_roll(self, now_s: float, state: AircraftState) -> float:
        if self._cruise_lock is None:
            forwards = abs(math.remainder(state.course_rad - state.yaw_rad, 2 * math.pi)) < \
                math.pi / 2
            if (now_s - self._mode_entered_s > CRUISE_LOCK_DELAY_S and forwards
                    and state.groundspeed_mps >= GPS_GND_CRS_MIN_SPD_MPS):
                self._cruise_lock = (state.lat_rad, state.lon_rad, state.course_rad)
            return 0.0
        lat0, lon0, course = self._cruise_lock
        n, e = flat_ne_m(state.lat_rad, state.lon_rad, lat0, lon0)
        return line_bank(n, e, course, state, self.nav)

    def _guided_target(self, now_s: float, state: AircraftState, tas: float) -> FlightTarget:
        """``mode_guided.cpp: ModeGuided::update``: roll from SET_ATTITUDE_TARGET while
        fresh (< 3 s), else GUIDED_CHANGE_HEADING, else the loiter; pitch likewise, else
        the altitude (GUIDED_CHANGE_ALTITUDE's slew, else the waypoint's); throttle
        forced while fresh and TRIM_THROTTLE > 1, else the autothrottle."""
        g = self.guided
        fresh_roll = now_s - g.roll_t < ATTITUDE_TIMEOUT_S
        fresh_pitch = now_s - g.pitch_t < ATTITUDE_TIMEOUT_S
        fresh_thr = (now_s - g.throttle_t < ATTITUDE_TIMEOUT_S
                     and self.param("TRIM_THROTTLE") > 1)
        fresh = fresh_roll or fresh_pitch or fresh_thr
        if self._forced_was_fresh and not fresh:
            self.guided_timeouts += 1           # quietly back to the loiter: no STATUSTEXT
        self._forced_was_fresh = fresh
        if fresh_roll:
            roll = g.forced_roll_rad
        elif g.heading_rad is not None:
            roll = heading_bank(g.heading_rad, state, use_course=g.heading_is_course,
                                accel_limit_mps2=g.heading_accel_mps2,
                                gain_per_s=self.nav.course_gain_per_s)
        else:
            roll = self._orbit_roll(state)
        alt = g.alt_m if g.alt_m is not None else self.target_alt_m
        if fresh_pitch:
            vertical: dict[str, float] = {"pitch_rad": g.forced_pitch_rad}
        else:
            vertical = {"gamma_rad": altitude_hold_gamma(alt, state)}
        if fresh_thr:
            return FlightTarget(roll_rad=roll, throttle=g.forced_throttle, **vertical)
        return FlightTarget(roll_rad=roll, airspeed_mps=tas, **vertical)
