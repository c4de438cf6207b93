"""What a companion computer knows of its vehicle: the latest telemetry, in SI.

:class:`Telemetry` holds the newest value of every field the link reads, ``None`` until
the message carrying it has arrived; :func:`digest` folds one received message of the
vehicle (already filtered to its system and autopilot component) into it:

* HEARTBEAT: armed (base_mode SAFETY_ARMED), custom mode, system_status (ArduPlane:
  ACTIVE while ``is_flying()``, CRITICAL in a failsafe; ``ArduPlane/GCS_Mavlink.cpp:
  vehicle_system_status``, 4.6.2), autopilot and type;
* GLOBAL_POSITION_INT: position (and in a local NED frame at ``origin``), velocity,
  altitude above home (``relative_alt``), and its ``time_boot_ms``; a fix at exactly
  lat 0, lon 0 is marked as no position (``position_valid``): it is what ArduPlane sends
  before its EKF has one (checked on ArduPlane 4.6.2 SITL: lat 0, lon 0, alt −0.05 m);
* ATTITUDE, VFR_HUD (airspeed as ArduPlane reports it, EAS: ``ArduPlane/GCS_Mavlink.cpp:
  vfr_hud_airspeed``), LOCAL_POSITION_NED (its time);
* GPS_RAW_INT (fix type, satellites), EKF_STATUS_REPORT (flags), GPS_GLOBAL_ORIGIN (the
  EKF origin), HOME_POSITION, EXTENDED_SYS_STATE (landed state), SYS_STATUS (sensor
  present/health bits, the pre-arm check among them), PARAM_VALUE (by name).

Pure data: no I/O. Times of the vehicle (``time_boot_ms``) are its own clock's, in s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import MODE_NAMES

__all__ = ["Telemetry", "digest"]


@dataclass(slots=True)
class Telemetry:
    """The latest telemetry, SI. ``None`` until the message carrying it has arrived."""

    vehicle_time_s: float | None = None   # time_boot_ms of the latest timed message
    lat_rad: float | None = None
    lon_rad: float | None = None
    alt_m: float | None = None            # MSL (= WGS-84 here)
    relative_alt_m: float | None = None   # above home (GLOBAL_POSITION_INT relative_alt)
    position_valid: bool = False          # the latest GLOBAL_POSITION_INT is not 0/0
    north_m: float | None = None          # relative to the link's origin
    east_m: float | None = None
    down_m: float | None = None
    v_north_mps: float | None = None
    v_east_mps: float | None = None
    v_down_mps: float | None = None
    roll_rad: float | None = None
    pitch_rad: float | None = None
    yaw_rad: float | None = None
    roll_rate_rps: float | None = None
    pitch_rate_rps: float | None = None
    yaw_rate_rps: float | None = None
    airspeed_mps: float | None = None     # VFR_HUD airspeed (equivalent/calibrated)
    groundspeed_mps: float | None = None
    climb_rate_mps: float | None = None
    throttle: float | None = None         # 0..1
    armed: bool | None = None
    mode: int | None = None
    system_status: int | None = None
    failsafe: bool | None = None          # HEARTBEAT system_status MAV_STATE_CRITICAL
    autopilot: int | None = None          # HEARTBEAT autopilot (MAV_AUTOPILOT_*)
    vehicle_type: int | None = None       # HEARTBEAT type (MAV_TYPE_*)
    position_time_s: float | None = None  # vehicle time of the last GLOBAL_POSITION_INT
    attitude_time_s: float | None = None
    gps_fix_type: int | None = None       # GPS_RAW_INT fix_type (GPS_FIX_TYPE_*)
    gps_satellites: int | None = None
    ekf_flags: int | None = None          # EKF_STATUS_REPORT flags (EKF_*)
    ekf_origin: GeodeticPoint | None = None   # GPS_GLOBAL_ORIGIN
    home: GeodeticPoint | None = None     # HOME_POSITION
    landed_state: int | None = None       # EXTENDED_SYS_STATE (MAV_LANDED_STATE_*)
    sensors_present: int | None = None    # SYS_STATUS onboard_control_sensors_present
    sensors_health: int | None = None     # ... _health
    params: dict[str, float] = field(default_factory=dict)   # PARAM_VALUE, by name

    @property
    def position_enu_m(self) -> tuple[float, float, float] | None:
        if self.north_m is None or self.east_m is None or self.down_m is None:
            return None
        return self.east_m, self.north_m, -self.down_m

    @property
    def velocity_enu_mps(self) -> tuple[float, float, float] | None:
        if self.v_north_mps is None or self.v_east_mps is None or self.v_down_mps is None:
            return None
        return self.v_east_mps, self.v_north_mps, -self.v_down_mps

    @property
    def mode_name(self) -> str | None:
        if self.mode is None:
            return None
        return MODE_NAMES.get(self.mode, f"MODE({self.mode})")


def _point(lat_e7: int, lon_e7: int, alt_mm: int) -> GeodeticPoint | None:
    """A geodetic point, or None for 0/0 (no point: what is sent before there is one) and
    out-of-range values."""
    if lat_e7 == 0 and lon_e7 == 0:
        return None
    try:
        return GeodeticPoint(wire.from_deg_e7(lat_e7), wire.from_deg_e7(lon_e7), alt_mm * 1e-3)
    except ValueError:               # out of range: not a point
        return None


def _text(value: Any) -> str:
    text = value.decode(errors="replace") if isinstance(value, bytes) else str(value)
    return text.rstrip("\x00")


def digest(t: Telemetry, kind: str, m: Any, origin: GeodeticPoint | None) -> None:
    """Fold message ``m`` (its type name ``kind``) of the vehicle into ``t``; positions
    in the local frame are relative to ``origin`` (not converted while it is None)."""
    if kind == "HEARTBEAT":
        t.armed = bool(m.base_mode & mv.MAV_MODE_FLAG_SAFETY_ARMED)
        t.mode = int(m.custom_mode)
        t.system_status = int(m.system_status)
        t.failsafe = t.system_status == mv.MAV_STATE_CRITICAL
        t.autopilot, t.vehicle_type = int(m.autopilot), int(m.type)
    elif kind == "GLOBAL_POSITION_INT":
        t.vehicle_time_s = t.position_time_s = m.time_boot_ms * 1e-3
        t.lat_rad, t.lon_rad = wire.from_deg_e7(m.lat), wire.from_deg_e7(m.lon)
        t.alt_m, t.relative_alt_m = m.alt * 1e-3, m.relative_alt * 1e-3
        t.position_valid = not (m.lat == 0 and m.lon == 0)
        t.v_north_mps, t.v_east_mps, t.v_down_mps = m.vx * 0.01, m.vy * 0.01, m.vz * 0.01
        if origin is not None:
            t.north_m, t.east_m, t.down_m = geodetic_to_ned(t.lat_rad, t.lon_rad, t.alt_m,
                                                            origin)
    elif kind == "ATTITUDE":
        t.vehicle_time_s = t.attitude_time_s = m.time_boot_ms * 1e-3
        t.roll_rad, t.pitch_rad, t.yaw_rad = m.roll, m.pitch, m.yaw
        t.roll_rate_rps, t.pitch_rate_rps, t.yaw_rate_rps = (m.rollspeed, m.pitchspeed,
                                                             m.yawspeed)
    elif kind == "VFR_HUD":
        t.airspeed_mps, t.groundspeed_mps = m.airspeed, m.groundspeed
        t.climb_rate_mps, t.throttle = m.climb, m.throttle / 100.0
    elif kind == "LOCAL_POSITION_NED":
        t.vehicle_time_s = m.time_boot_ms * 1e-3
    elif kind == "GPS_RAW_INT":
        t.gps_fix_type, t.gps_satellites = int(m.fix_type), int(m.satellites_visible)
    elif kind == "EKF_STATUS_REPORT":
        t.ekf_flags = int(m.flags)
    elif kind == "GPS_GLOBAL_ORIGIN":
        t.ekf_origin = _point(m.latitude, m.longitude, m.altitude)
    elif kind == "HOME_POSITION":
        t.home = _point(m.latitude, m.longitude, m.altitude)
    elif kind == "EXTENDED_SYS_STATE":
        t.landed_state = int(m.landed_state)
    elif kind == "SYS_STATUS":
        t.sensors_present = int(m.onboard_control_sensors_present)
        t.sensors_health = int(m.onboard_control_sensors_health)
    elif kind == "PARAM_VALUE":
        name = _text(m.param_id)
        if name and (len(t.params) < 1024 or name in t.params):
            t.params[name] = float(m.param_value)
