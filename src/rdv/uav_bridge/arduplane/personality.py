"""The ArduPlane personality: its identity, parameters, streams and telemetry, and the
composition of its concerns (:mod:`.modes`, :mod:`.flight`, :mod:`.commands`,
:mod:`.setpoints`, :mod:`.missions`; ArduPilot's common GCS behaviour is
:mod:`rdv.uav_bridge.gcs_common`).

Sources: ArduPlane 4.6.2 itself, its SITL in ../shared/sitl probed by
``tests/integration/parity/probe.py`` (answers recorded in
``tests/data/sitl/arduplane-4.6.2.json``), and its source at that commit (1ebd4d996e, the
Plane-4.6 branch), cited ``file: function`` (in 4.6.2 ArduPlane's MAVLink handlers are in
``ArduPlane/GCS_Mavlink.cpp``; the common ones in ``libraries/GCS_MAVLink/GCS_Common.cpp``).
``src/rdv/uav_bridge/README.md`` has the table: the SITL's answer beside the emulator's.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.arduplane.commands import CommandsMixin
from rdv.uav_bridge.arduplane.flight import FlightMixin
from rdv.uav_bridge.arduplane.missions import MissionsMixin
from rdv.uav_bridge.arduplane.modes import (
    GUIDED_FAMILY,
    MODE_FBWB,
    MODE_MANUAL,
    Guided,
    ModesMixin,
    Takeoff,
)
from rdv.uav_bridge.arduplane.setpoints import SetpointsMixin
from rdv.uav_bridge.gcs_common import TIMESYNC_PERIOD_S, GcsCommon
from rdv.uav_bridge.navigation import NavGains
from rdv.uav_bridge.state import AircraftState
from rdv.uav_bridge.telemetry import Encoder, make_message
from rdv.uav_bridge.vehicle import Param, Vehicle, VehicleConfig

__all__ = ["FIRMWARE_VERSION", "ArduPlane"]

FIRMWARE_VERSION = (4, 6, 2)
_m = mv
# REQUEST_DATA_STREAM groups → (SRn_ suffix, messages), as ArduPlane's stream tables
# (4.6.2 ArduPlane/GCS_Mavlink.cpp: STREAM_*_msgs) have them for the
# messages the bridge has.
STREAM_GROUPS: dict[int, tuple[str, tuple[int, ...]]] = {
    _m.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_SENS", (
        _m.MAVLINK_MSG_ID_RAW_IMU, _m.MAVLINK_MSG_ID_SCALED_IMU2, _m.MAVLINK_MSG_ID_SCALED_IMU3,
        _m.MAVLINK_MSG_ID_SCALED_PRESSURE, _m.MAVLINK_MSG_ID_SCALED_PRESSURE2,
        _m.MAVLINK_MSG_ID_AIRSPEED)),
    _m.MAV_DATA_STREAM_EXTENDED_STATUS: ("EXT_STAT", (
        _m.MAVLINK_MSG_ID_SYS_STATUS, _m.MAVLINK_MSG_ID_POWER_STATUS, _m.MAVLINK_MSG_ID_MEMINFO,
        _m.MAVLINK_MSG_ID_MISSION_CURRENT, _m.MAVLINK_MSG_ID_GPS_RAW_INT,
        _m.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, _m.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT)),
    _m.MAV_DATA_STREAM_POSITION: ("POSITION", (
        _m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _m.MAVLINK_MSG_ID_LOCAL_POSITION_NED)),
    _m.MAV_DATA_STREAM_RAW_CONTROLLER: ("RAW_CTRL", ()),
    _m.MAV_DATA_STREAM_RC_CHANNELS: ("RC_CHAN", (
        _m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, _m.MAVLINK_MSG_ID_RC_CHANNELS)),
    _m.MAV_DATA_STREAM_EXTRA1: ("EXTRA1", (
        _m.MAVLINK_MSG_ID_ATTITUDE, _m.MAVLINK_MSG_ID_SIMSTATE, _m.MAVLINK_MSG_ID_AHRS2,
        _m.MAVLINK_MSG_ID_AOA_SSA, _m.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4)),
    _m.MAV_DATA_STREAM_EXTRA2: ("EXTRA2", (_m.MAVLINK_MSG_ID_VFR_HUD,)),
    _m.MAV_DATA_STREAM_EXTRA3: ("EXTRA3", (
        _m.MAVLINK_MSG_ID_AHRS, _m.MAVLINK_MSG_ID_WIND, _m.MAVLINK_MSG_ID_SYSTEM_TIME,
        _m.MAVLINK_MSG_ID_TERRAIN_REQUEST, _m.MAVLINK_MSG_ID_TERRAIN_REPORT,
        _m.MAVLINK_MSG_ID_BATTERY_STATUS, _m.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
        _m.MAVLINK_MSG_ID_VIBRATION)),
    _m.MAV_DATA_STREAM_EXTRA3 + 1: ("PARAMS", ()),      # 12 in ArduPilot's numbering
    _m.MAV_DATA_STREAM_EXTRA3 + 2: ("ADSB", ()),
}
# SRn_ defaults of ArduPlane 4.6.2 as SITL reports them (all 1 Hz, PARAMS 10, ADSB 5).
SR_DEFAULTS = {"RAW_SENS": 1, "EXT_STAT": 1, "RC_CHAN": 1, "RAW_CTRL": 1, "POSITION": 1,
               "EXTRA1": 1, "EXTRA2": 1, "EXTRA3": 1, "PARAMS": 10, "ADSB": 5}
SR_LINKS = 3                        # SR0_ .. SR2_ (the bridge's one link reads SR0_)


class ArduPlane(ModesMixin, FlightMixin, CommandsMixin, SetpointsMixin, MissionsMixin,
                GcsCommon, Vehicle):
    """The ArduPlane personality (see the package docstring)."""

    NAME: ClassVar[str] = "arduplane"
    STREAM_GROUPS = STREAM_GROUPS

    def __init__(self, cfg: VehicleConfig, mav: Any, envelope: Any, state: AircraftState,
                 *, nav: NavGains | None = None) -> None:
        self._cruise_tas = cfg.cruise_airspeed_mps
        self._eas_to_tas0 = state.eas_to_tas
        self._terrain_ask = False
        super().__init__(cfg, mav, envelope, state)
        self.nav = nav or NavGains()
        here = GeodeticPoint(state.lat_rad, state.lon_rad, state.alt_m)
        # On the ground: disarmed in MANUAL (INITIAL_MODE 0), home at the first fix, i.e.
        # where it stands (Plane.cpp: update_GPS_10Hz). In the air (no ArduPlane starts
        # there): armed, FBWB, home on the ground below (the origin's altitude).
        self.armed = not state.on_ground
        self.mode = MODE_MANUAL if state.on_ground else self.AIR_START_MODE
        self._home: GeodeticPoint | None = (
            here if state.on_ground else GeodeticPoint(state.lat_rad, state.lon_rad,
                                                       cfg.origin.alt_m))
        self.next_wp = here
        self.prev_wp = here
        self.next_wp_ccw = False
        self.loiter_dir_ccw = False                 # Plane::loiter.direction (radius > 1)
        self.loiter_reached = True                  # Plane::loiter.start_time_ms != 0
        self.target_alt_m = state.alt_m
        self.new_airspeed_eas: float | None = None  # DO_CHANGE_SPEED, reset on mode entry
        self.guided = Guided()
        self.takeoff = Takeoff()
        self.flying_since_s: float | None = None if state.on_ground else 0.0
        self._cruise_lock: tuple[float, float, float] | None = None
        self._mode_entered_s = 0.0
        self._gcs_seen_s: float | None = None
        self._last_t = 0.0
        self._forced_was_fresh = False
        self.guided_timeouts = 0
        self._pending_rtl = False
        self.nav_out = (0.0, 0.0, 0.0, 0.0, 0.0)     # roll, pitch, bearing, wp_dist, alt_err
        self.handlers.update(self.gcs_handlers())
        self.handlers.update({
            "HEARTBEAT": self._on_heartbeat,
            "SET_MODE": self._on_set_mode,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_set_position_target_global_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            **self.mission_handlers(),
        })
        self.commands = {**self.gcs_commands(), **self.plane_commands()}
        # ArduPilot sends HOME_POSITION and GPS_GLOBAL_ORIGIN when they are set.
        self.reply(self.gps_global_origin(0.0))
        self.announce_home(0.0)

    AIR_START_MODE: ClassVar[int] = MODE_FBWB

    # ================================================================== parameters

    def make_params(self) -> list[Param]:
        """ArduPlane's names and types (4.6.2, as SITL reports them) for what the bridge
        has; airspeeds are EAS in m/s. The airframe's envelope bounds AIRSPEED_MIN/MAX,
        so they are read-only here."""
        env = self.envelope
        i8, i16, i32 = mv.MAV_PARAM_TYPE_INT8, mv.MAV_PARAM_TYPE_INT16, mv.MAV_PARAM_TYPE_INT32
        f32 = mv.MAV_PARAM_TYPE_REAL32
        cruise_eas = self._cruise_tas / self._eas_to_tas0
        lo, hi = math.ceil(env.min_eas_mps), math.floor(env.max_eas_mps)
        params = [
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
            # AP_Arming.cpp: ARMING_CHECK (1 = all); mode_takeoff.cpp: var_info
            Param("ARMING_CHECK", i32, 1.0, True, 0, 2**31 - 1),
            Param("TKOFF_ALT", i16, 50.0, True, 0, 200),
            Param("TKOFF_DIST", i16, 200.0, True, 0, 500),
            Param("TKOFF_LVL_ALT", i16, 10.0, True, 0, 50),
            Param("TKOFF_LVL_PITCH", i8, 15.0, True, 0, 30),
            Param("TKOFF_THR_MAX", i8, 0.0, True, 0, 100),
        ]
        for link in range(SR_LINKS):
            params += [Param(f"SR{link}_{suffix}", i16, float(hz), True, 0, 50)
                       for suffix, hz in SR_DEFAULTS.items()]
        return params

    def fixed_interval_s(self, msg_id: int) -> float | None:
        """HEARTBEAT at 1 Hz; the vehicle's own TIMESYNC request every 10 s."""
        if msg_id == mv.MAVLINK_MSG_ID_TIMESYNC:
            return TIMESYNC_PERIOD_S
        return super().fixed_interval_s(msg_id)

    # ================================================================== identity

    def home(self) -> GeodeticPoint | None:
        return self._home

    def announce_home(self, now_s: float) -> None:
        """HOME_POSITION to the link when home is set (``AP_AHRS: set_home`` →
        ``gcs().send_message(MSG_HOME)``)."""
        msg = self.home_position(now_s)
        if msg is not None:
            self.reply(msg)

    def is_flying(self, state: AircraftState) -> bool:
        return not state.on_ground

    def base_mode(self) -> int:
        """``GCS_Mavlink.cpp: GCS_MAVLINK_Plane::base_mode``: CUSTOM_MODE_ENABLED,
        STABILIZE (every mode, training_manual_* being off), GUIDED for the navigating
        modes, MANUAL_INPUT with STICK_MIXING ≠ 0, SAFETY_ARMED when armed."""
        flags = mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mv.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in GUIDED_FAMILY:
            flags |= mv.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.param("STICK_MIXING") != 0:
            flags |= mv.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            flags |= mv.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def system_status(self) -> int:
        """CRITICAL in a failsafe, ACTIVE when flying, else STANDBY
        (``GCS_Mavlink.cpp: GCS_MAVLINK_Plane::vehicle_system_status``)."""
        if self.failsafe:
            return mv.MAV_STATE_CRITICAL
        return mv.MAV_STATE_ACTIVE if self.flying_since_s is not None else mv.MAV_STATE_STANDBY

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
        """``GCS_Mavlink.cpp: GCS_MAVLINK_Plane::capabilities`` | ``GCS_Common.cpp:
        GCS_MAVLINK::capabilities``, less what the bridge lacks (compass calibration,
        FTP, fence, rally, terrain); version 4.6.2 official."""
        major, minor, patch = FIRMWARE_VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mv.FIRMWARE_VERSION_TYPE_OFFICIAL
        return self._mav.autopilot_version_encode(self.CAPABILITIES, sw, 0, 0, 0, [0] * 8,
                                                  [0] * 8, [0] * 8, 0, 0, self.cfg.system_id)

    # ================================================================== telemetry

    def make_encoders(self) -> dict[int, Encoder]:
        """ArduPlane's own messages: navigation (NAV_CONTROLLER_OUTPUT and
        POSITION_TARGET_GLOBAL_INT, none in MANUAL: ``GCS_Mavlink.cpp:
        send_nav_controller_output, get_target_location``), MISSION_CURRENT, WIND (still
        air), EXTENDED_SYS_STATE, TERRAIN_REQUEST (the block under it, every other
        EXTRA3 cycle: nobody answers), the TIMESYNC request."""
        m = mv

        def nav_controller_output(now_s: float, s: AircraftState) -> Any | None:
            if self.mode == MODE_MANUAL:
                return None
            roll, pitch, bearing, dist, alt_err = self.nav_out
            return make_message(m.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
                                nav_roll=math.degrees(roll), nav_pitch=math.degrees(pitch),
                                nav_bearing=round(math.degrees(bearing)),
                                target_bearing=round(math.degrees(bearing)),
                                wp_dist=min(round(dist), wire.UINT16_MAX), alt_error=alt_err)

        def position_target(now_s: float, s: AircraftState) -> Any | None:
            if self.mode == MODE_MANUAL:
                return None
            wp = self.next_wp
            return make_message(m.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
                                time_boot_ms=int(now_s * 1000) & 0xFFFFFFFF,
                                coordinate_frame=m.MAV_FRAME_GLOBAL, type_mask=0xFF8,
                                lat_int=wire.deg_e7(wp.lat_rad), lon_int=wire.deg_e7(wp.lon_rad),
                                alt=wp.alt_m)

        def extended_sys_state(now_s: float, s: AircraftState) -> Any:
            landed = (m.MAV_LANDED_STATE_ON_GROUND if self.flying_since_s is None
                      else m.MAV_LANDED_STATE_TAKEOFF if self.takeoff.climbing
                      else m.MAV_LANDED_STATE_IN_AIR)
            return m.MAVLink_extended_sys_state_message(m.MAV_VTOL_STATE_UNDEFINED, landed)

        def terrain_request(now_s: float, s: AircraftState) -> Any | None:
            self._terrain_ask = not self._terrain_ask
            if not self._terrain_ask:
                return None
            return make_message(m.MAVLINK_MSG_ID_TERRAIN_REQUEST, lat=wire.deg_e7(s.lat_rad),
                                lon=wire.deg_e7(s.lon_rad), grid_spacing=100,
                                mask=(1 << 56) - 1)

        return {
            m.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
            m.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: position_target,
            m.MAVLINK_MSG_ID_MISSION_CURRENT: lambda t, s: make_message(
                m.MAVLINK_MSG_ID_MISSION_CURRENT, seq=0, total=0,
                mission_state=m.MISSION_STATE_NO_MISSION, mission_mode=0),
            m.MAVLINK_MSG_ID_WIND: lambda t, s: make_message(m.MAVLINK_MSG_ID_WIND),
            m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
            m.MAVLINK_MSG_ID_TERRAIN_REQUEST: terrain_request,
            m.MAVLINK_MSG_ID_TIMESYNC: self.timesync_request,
        }

    def _on_heartbeat(self, m: Any, now_s: float, state: AircraftState) -> None:
        """A HEARTBEAT from SYSID_MYGCS keeps the GCS failsafe away
        (``GCS_Common.cpp: GCS_MAVLINK::handle_heartbeat``)."""
        if m.get_srcSystem() == int(self.param("SYSID_MYGCS")):
            self._gcs_seen_s = now_s



