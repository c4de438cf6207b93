"""Telemetry every ArduPilot vehicle streams, encoded from the SI aircraft state. No sockets.

:func:`common_encoders` gives, per MAVLink message id, a function ``(now_s, state) ->
message | None`` for the messages ArduPilot's GCS library sends whatever the vehicle
(``GCS_Common.cpp: GCS_MAVLINK::try_send_message``): position, attitude, the estimator
(AHRS, AHRS2, EKF_STATUS_REPORT), the sensors SITL simulates (RAW_IMU, SCALED_IMU2/3,
SCALED_PRESSURE/2, AIRSPEED, VIBRATION), power (SYS_STATUS, BATTERY_STATUS,
POWER_STATUS), outputs (RC_CHANNELS, SERVO_OUTPUT_RAW, ESC_TELEMETRY_1_TO_4), MEMINFO,
SYSTEM_TIME, SIMSTATE, TERRAIN_REPORT. A personality adds its own (HEARTBEAT, mission and
navigation messages). The values are what a simulated vehicle would read from its
sensors in still air with a full battery; the probe (``tests/integration/parity``) checks
which messages come and at which rate, never these values, which are the airframe's.

:func:`make_message` builds any message by id from the fields given, the others zero
(arrays of zeros), so an encoder names only what it knows.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

from rdv.math.geodesy import geodetic_to_ned
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.inner_loops import G_MPS2, clamp
from rdv.uav_bridge.state import AircraftState

__all__ = ["Encoder", "common_encoders", "make_message"]

Encoder = Callable[[float, AircraftState], Any]

_ZERO = {"char": b"", "float": 0.0, "double": 0.0}
# EKF_STATUS_REPORT flags of a healthy EKF with GPS: attitude, horizontal and vertical
# velocity, relative and absolute horizontal position, absolute vertical position,
# predicted horizontal position (common.xml ESTIMATOR_STATUS_FLAGS)
EKF_HEALTHY = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512
ISA_P0_PA, ISA_T0_K = 101_325.0, 288.15
BATTERY_V, BATTERY_CELLS = 12.6, 3


def make_message(msg_id: int, **fields: Any) -> Any:
    """Message ``msg_id`` with ``fields``; every other field zero (or an array of zeros)."""
    cls = mv.mavlink_map[msg_id]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        if name in fields:
            args.append(fields[name])
            continue
        zero = _ZERO.get(kind, 0)
        n = lengths[name]
        args.append(zero if n == 0 or kind == "char" else [zero] * n)
    return cls(*args)


def _isa(alt_m: float) -> tuple[float, float]:
    """(static pressure Pa, temperature K) of the ISA troposphere."""
    t = ISA_T0_K - 0.0065 * clamp(alt_m, -500.0, 11_000.0)
    return ISA_P0_PA * (t / ISA_T0_K) ** 5.2559, t


def _body_accel_mss(s: AircraftState) -> tuple[float, float, float]:
    """Specific force in body axes of steady flight (what an accelerometer reads): the
    load of a coordinated turn along −z, gravity's share along x when pitched."""
    n = 1.0 / max(math.cos(s.roll_rad), 0.2)
    return (-G_MPS2 * math.sin(s.pitch_rad), 0.0, -G_MPS2 * n * math.cos(s.pitch_rad))


def _ms(now_s: float) -> int:
    return int(now_s * 1000.0) & 0xFFFFFFFF


def _us(now_s: float) -> int:
    return int(now_s * 1e6)


def global_position_int(v: Any, now_s: float, s: AircraftState) -> Any:
    home = v.home()
    rel = s.alt_m - (home.alt_m if home is not None else 0.0)
    return v._mav.global_position_int_encode(
        _ms(now_s), wire.deg_e7(s.lat_rad), wire.deg_e7(s.lon_rad), wire.mm_int32(s.alt_m),
        wire.mm_int32(rel), wire.cm_s_int16(s.v_north_mps), wire.cm_s_int16(s.v_east_mps),
        wire.cm_s_int16(s.v_down_mps), wire.cdeg_heading(s.yaw_rad))


def local_position_ned(v: Any, now_s: float, s: AircraftState) -> Any:
    n, e, d = geodetic_to_ned(s.lat_rad, s.lon_rad, s.alt_m, v.cfg.origin)
    return v._mav.local_position_ned_encode(_ms(now_s), n, e, d, s.v_north_mps, s.v_east_mps,
                                            s.v_down_mps)


def attitude(v: Any, now_s: float, s: AircraftState) -> Any:
    return v._mav.attitude_encode(_ms(now_s), s.roll_rad, s.pitch_rad, s.yaw_rad,
                                  s.roll_rate_rps, s.pitch_rate_rps, s.yaw_rate_rps)


def attitude_quaternion(v: Any, now_s: float, s: AircraftState) -> Any:
    q = wire.quaternion_from_euler(s.roll_rad, s.pitch_rad, s.yaw_rad)
    return v._mav.attitude_quaternion_encode(_ms(now_s), *q, s.roll_rate_rps, s.pitch_rate_rps,
                                             s.yaw_rate_rps)


def vfr_hud(v: Any, now_s: float, s: AircraftState) -> Any:
    return v._mav.vfr_hud_encode(s.eas_mps, s.groundspeed_mps, wire.heading_deg_int(s.yaw_rad),
                                 round(clamp(s.throttle, 0.0, 1.0) * 100.0), s.alt_m,
                                 s.climb_rate_mps)


def gps_raw_int(v: Any, now_s: float, s: AircraftState) -> Any:
    return v._mav.gps_raw_int_encode(
        _us(now_s), mv.GPS_FIX_TYPE_3D_FIX, wire.deg_e7(s.lat_rad), wire.deg_e7(s.lon_rad),
        wire.mm_int32(s.alt_m), 80, 120,
        min(round(s.groundspeed_mps * 100.0), wire.UINT16_MAX - 1),
        wire.cdeg_heading(s.course_rad), 12)


def ahrs2(v: Any, now_s: float, s: AircraftState) -> Any:
    return make_message(mv.MAVLINK_MSG_ID_AHRS2, roll=s.roll_rad, pitch=s.pitch_rad,
                        yaw=s.yaw_rad, altitude=s.alt_m, lat=wire.deg_e7(s.lat_rad),
                        lng=wire.deg_e7(s.lon_rad))


def simstate(v: Any, now_s: float, s: AircraftState) -> Any:
    ax, ay, az = _body_accel_mss(s)
    return make_message(mv.MAVLINK_MSG_ID_SIMSTATE, roll=s.roll_rad, pitch=s.pitch_rad,
                        yaw=s.yaw_rad, xacc=ax, yacc=ay, zacc=az, xgyro=s.roll_rate_rps,
                        ygyro=s.pitch_rate_rps, zgyro=s.yaw_rate_rps,
                        lat=wire.deg_e7(s.lat_rad), lng=wire.deg_e7(s.lon_rad))


def imu(msg_id: int, v: Any, now_s: float, s: AircraftState) -> Any:
    """RAW_IMU / SCALED_IMU2 / SCALED_IMU3: mg and mrad/s."""
    ax, ay, az = (round(a / G_MPS2 * 1000.0) for a in _body_accel_mss(s))
    stamp = ({"time_usec": _us(now_s)} if msg_id == mv.MAVLINK_MSG_ID_RAW_IMU
             else {"time_boot_ms": _ms(now_s)})
    return make_message(msg_id, xacc=ax, yacc=ay, zacc=az, temperature=4500,
                        xgyro=round(s.roll_rate_rps * 1000.0),
                        ygyro=round(s.pitch_rate_rps * 1000.0),
                        zgyro=round(s.yaw_rate_rps * 1000.0), **stamp)


def pressure(msg_id: int, v: Any, now_s: float, s: AircraftState) -> Any:
    """SCALED_PRESSURE / SCALED_PRESSURE2: ISA static pressure, the dynamic pressure."""
    p, t = _isa(s.alt_m)
    q_pa = 0.5 * s.air_density_kgpm3 * s.airspeed_mps ** 2
    return make_message(msg_id, time_boot_ms=_ms(now_s), press_abs=p / 100.0,
                        press_diff=q_pa / 100.0, temperature=round((t - 273.15) * 100))


def airspeed(v: Any, now_s: float, s: AircraftState) -> Any:
    _, t = _isa(s.alt_m)
    return make_message(mv.MAVLINK_MSG_ID_AIRSPEED, airspeed=s.eas_mps,
                        raw_press=0.5 * s.air_density_kgpm3 * s.airspeed_mps ** 2,
                        temperature=round((t - 273.15) * 100))


def battery_status(v: Any, now_s: float, s: AircraftState) -> Any:
    cell_mv = round(BATTERY_V / BATTERY_CELLS * 1000.0)
    voltages = [cell_mv] * BATTERY_CELLS + [wire.UINT16_MAX] * (10 - BATTERY_CELLS)
    return make_message(mv.MAVLINK_MSG_ID_BATTERY_STATUS, id=0,
                        battery_function=mv.MAV_BATTERY_FUNCTION_UNKNOWN,
                        type=mv.MAV_BATTERY_TYPE_UNKNOWN, temperature=32767,
                        voltages=voltages, current_battery=round(s.throttle * 1000),
                        current_consumed=-1, energy_consumed=-1, battery_remaining=100,
                        charge_state=mv.MAV_BATTERY_CHARGE_STATE_OK)


def rc_channels(v: Any, now_s: float, s: AircraftState) -> Any:
    """SITL's RC: centred sticks, throttle low, no mode switch (FLTMODE_CH 8 at 1500)."""
    chans = {f"chan{i}_raw": 1500 for i in range(1, 17)}
    chans["chan3_raw"] = 1000
    return make_message(mv.MAVLINK_MSG_ID_RC_CHANNELS, time_boot_ms=_ms(now_s), chancount=16,
                        rssi=255, **chans)


def servo_output_raw(v: Any, now_s: float, s: AircraftState) -> Any:
    servos = {f"servo{i}_raw": 1500 for i in range(1, 5)}
    servos["servo3_raw"] = 1000 + round(clamp(s.throttle, 0.0, 1.0) * 1000)
    return make_message(mv.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, time_usec=_us(now_s) & 0xFFFFFFFF,
                        **servos)


def esc_telemetry(v: Any, now_s: float, s: AircraftState) -> Any:
    rpm = round(clamp(s.throttle, 0.0, 1.0) * 6000)
    return make_message(mv.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4, rpm=[rpm, 0, 0, 0],
                        voltage=[round(BATTERY_V * 100), 0, 0, 0])


def terrain_report(v: Any, now_s: float, s: AircraftState) -> Any:
    """Flat ground at home's altitude (the bridge has no terrain)."""
    home = v.home()
    ground = home.alt_m if home is not None else v.cfg.origin.alt_m
    return make_message(mv.MAVLINK_MSG_ID_TERRAIN_REPORT, lat=wire.deg_e7(s.lat_rad),
                        lon=wire.deg_e7(s.lon_rad), spacing=100, terrain_height=ground,
                        current_height=s.alt_m - ground, pending=0, loaded=504)


def _fixed(msg_id: int, **fields: Any) -> Callable[[Any, float, AircraftState], Any]:
    return lambda v, now_s, s: make_message(msg_id, **fields)


_ENCODERS: dict[int, Callable[[Any, float, AircraftState], Any]] = {
    mv.MAVLINK_MSG_ID_SYS_STATUS: lambda v, t, s: v.sys_status(),
    mv.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mv.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mv.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mv.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    mv.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mv.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mv.MAVLINK_MSG_ID_SYSTEM_TIME: lambda v, t, s: make_message(
        mv.MAVLINK_MSG_ID_SYSTEM_TIME, time_boot_ms=_ms(t)),
    mv.MAVLINK_MSG_ID_AHRS: _fixed(mv.MAVLINK_MSG_ID_AHRS),
    mv.MAVLINK_MSG_ID_AHRS2: ahrs2,
    mv.MAVLINK_MSG_ID_EKF_STATUS_REPORT: _fixed(
        mv.MAVLINK_MSG_ID_EKF_STATUS_REPORT, flags=EKF_HEALTHY, velocity_variance=0.02,
        pos_horiz_variance=0.01, pos_vert_variance=0.01, compass_variance=0.01),
    mv.MAVLINK_MSG_ID_SIMSTATE: simstate,
    mv.MAVLINK_MSG_ID_RAW_IMU: functools.partial(imu, mv.MAVLINK_MSG_ID_RAW_IMU),
    mv.MAVLINK_MSG_ID_SCALED_IMU2: functools.partial(imu, mv.MAVLINK_MSG_ID_SCALED_IMU2),
    mv.MAVLINK_MSG_ID_SCALED_IMU3: functools.partial(imu, mv.MAVLINK_MSG_ID_SCALED_IMU3),
    mv.MAVLINK_MSG_ID_SCALED_PRESSURE: functools.partial(pressure,
                                                        mv.MAVLINK_MSG_ID_SCALED_PRESSURE),
    mv.MAVLINK_MSG_ID_SCALED_PRESSURE2: functools.partial(pressure,
                                                         mv.MAVLINK_MSG_ID_SCALED_PRESSURE2),
    mv.MAVLINK_MSG_ID_AIRSPEED: airspeed,
    mv.MAVLINK_MSG_ID_AOA_SSA: lambda v, t, s: make_message(
        mv.MAVLINK_MSG_ID_AOA_SSA, time_usec=_us(t), AOA=math.degrees(s.alpha_rad),
        SSA=math.degrees(s.beta_rad)),
    mv.MAVLINK_MSG_ID_VIBRATION: lambda v, t, s: make_message(
        mv.MAVLINK_MSG_ID_VIBRATION, time_usec=_us(t), vibration_x=0.01, vibration_y=0.01,
        vibration_z=0.01),
    mv.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mv.MAVLINK_MSG_ID_POWER_STATUS: _fixed(mv.MAVLINK_MSG_ID_POWER_STATUS, Vcc=5000),
    mv.MAVLINK_MSG_ID_MEMINFO: _fixed(mv.MAVLINK_MSG_ID_MEMINFO, freemem=65535,
                                     freemem32=131072),
    mv.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    mv.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    mv.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4: esc_telemetry,
    mv.MAVLINK_MSG_ID_TERRAIN_REPORT: terrain_report,
    mv.MAVLINK_MSG_ID_HOME_POSITION: lambda v, t, s: v.home_position(t),
    mv.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: lambda v, t, s: v.gps_global_origin(t),
    mv.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda v, t, s: v.autopilot_version(),
}


def common_encoders(v: Any) -> dict[int, Encoder]:
    """The common encoders bound to vehicle ``v`` (a :class:`rdv.uav_bridge.vehicle.Vehicle`)."""
    return {msg_id: functools.partial(fn, v) for msg_id, fn in _ENCODERS.items()}
