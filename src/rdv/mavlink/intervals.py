"""Ask for what you use: the telemetry streams a companion sets on its own link.

An ArduPilot link streams every message of its stream groups at the SRn_* rates (1 Hz
each by default): on ArduPlane 4.6.2 SITL's SERIAL1, 29 message types in MANUAL
(NAV_CONTROLLER_OUTPUT and POSITION_TARGET_GLOBAL_INT join them in flight), besides
HEARTBEAT, STATUSTEXT, ArduPilot's own TIMESYNC requests, and HOME_POSITION and
GPS_GLOBAL_ORIGIN when they are set. Every one costs decoding on a shared CPU and
bandwidth on a serial link, so the companion sets, with MAV_CMD_SET_MESSAGE_INTERVAL,
the interval of each message it uses and turns off (−1) every other message of the
groups (:data:`ARDUPILOT_STREAMS`: the STREAM_*_msgs tables of
``ArduPlane/GCS_Mavlink.cpp``, 4.6.2; on master they moved to
``libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp``. ``GCS_Common.cpp:
set_message_interval``: −1 stops a message, an id without an ap_message is DENIED). The
setting is per link (channel): a ground station on another port keeps its own streams.
After it, SITL sends this link only the messages asked for, HEARTBEAT, STATUSTEXT,
PARAM_VALUE when a parameter changes, TIMESYNC and COMMAND_ACK
(``tests/integration/agent/test_companion_sitl.py``).

A message a firmware does not have is refused (DENIED on SITL: MCU_STATUS,
HYGROMETER_SENSOR); it is not sent either.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping

from rdv.mavlink.link import CommandTimeout, VehicleLink

__all__ = ["ARDUPILOT_STREAMS", "PROTOCOL_MESSAGES", "agent_streams", "ask_for_streams"]

log = logging.getLogger("rdv.mavlink.intervals")

# ArduPlane/GCS_Mavlink.cpp (4.6.2): STREAM_<group>_msgs, as MAVLink message names
# (GCS_Common.cpp: mavlink_id_to_ap_message_id: MSG_LOCATION is GLOBAL_POSITION_INT,
# MSG_CURRENT_WAYPOINT MISSION_CURRENT, MSG_LANDING DEEPSTALL, MSG_ESC_TELEMETRY
# ESC_TELEMETRY_1_TO_4, MSG_SERVO_OUT RC_CHANNELS_SCALED, which Plane never sends:
# try_send_message). The PARAMS group is the parameter protocol's own answer stream, and
# ADSB carries other aircraft only when an ADS-B receiver is fitted; both are left as
# they are. MCU_STATUS and HYGROMETER_SENSOR exist only in builds with MCU monitoring
# or a hygrometer (HAL_WITH_MCU_MONITORING, AP_AIRSPEED_HYGROMETER_ENABLE): SITL refuses
# them, DENIED.
ARDUPILOT_STREAMS: dict[str, tuple[str, ...]] = {
    "RAW_SENSORS": ("RAW_IMU", "SCALED_IMU2", "SCALED_IMU3", "SCALED_PRESSURE",
                    "SCALED_PRESSURE2", "SCALED_PRESSURE3", "AIRSPEED"),
    "EXTENDED_STATUS": ("SYS_STATUS", "POWER_STATUS", "MCU_STATUS", "MEMINFO",
                        "MISSION_CURRENT", "GPS_RAW_INT", "GPS_RTK", "GPS2_RAW", "GPS2_RTK",
                        "NAV_CONTROLLER_OUTPUT", "FENCE_STATUS",
                        "POSITION_TARGET_GLOBAL_INT"),
    "POSITION": ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    "RAW_CONTROLLER": ("RC_CHANNELS_SCALED",),
    "RC_CHANNELS": ("SERVO_OUTPUT_RAW", "RC_CHANNELS", "RC_CHANNELS_RAW"),
    "EXTRA1": ("ATTITUDE", "SIMSTATE", "AHRS2", "RPM", "AOA_SSA", "PID_TUNING", "DEEPSTALL",
               "ESC_TELEMETRY_1_TO_4", "EFI_STATUS", "HYGROMETER_SENSOR"),
    "EXTRA2": ("VFR_HUD",),
    "EXTRA3": ("AHRS", "WIND", "RANGEFINDER", "DISTANCE_SENSOR", "SYSTEM_TIME",
               "TERRAIN_REPORT", "TERRAIN_REQUEST", "BATTERY_STATUS",
               "GIMBAL_DEVICE_ATTITUDE_STATUS", "OPTICAL_FLOW", "MAG_CAL_REPORT",
               "MAG_CAL_PROGRESS", "EKF_STATUS_REPORT", "VIBRATION"),
}

# What arrives without being a stream: the heartbeat, text, the answers to requests, and
# ArduPilot's own TIMESYNC requests and parameter announcements.
PROTOCOL_MESSAGES = frozenset({"HEARTBEAT", "STATUSTEXT", "COMMAND_ACK", "TIMESYNC",
                               "PARAM_VALUE"})


def agent_streams(position_hz: float) -> dict[str, float]:
    """What the fixed-wing agent uses (Hz of the vehicle's clock): its position at the
    control rate; the state of its airspeed and flight a few times a second; what its
    position is gated on (fix, EKF, origin, home) once a second or slower."""
    return {"GLOBAL_POSITION_INT": position_hz, "VFR_HUD": 2.0, "EXTENDED_SYS_STATE": 1.0,
            "GPS_RAW_INT": 1.0, "EKF_STATUS_REPORT": 1.0, "GPS_GLOBAL_ORIGIN": 0.2,
            "HOME_POSITION": 0.2}


def ask_for_streams(link: VehicleLink, rates: Mapping[str, float]) -> dict[str, int | None]:
    """Set each message of ``rates`` to its rate (Hz; ≤ 0: off) and turn off every other
    message of :data:`ARDUPILOT_STREAMS`, one command at a time. Returns each message's
    MAV_RESULT (None: no answer)."""
    plan = dict.fromkeys((m for group in ARDUPILOT_STREAMS.values() for m in group), 0.0)
    plan.update(rates)
    results: dict[str, int | None] = {}
    for message, hz in plan.items():
        try:
            results[message] = link.set_message_interval(message, hz)
        except CommandTimeout:
            results[message] = None
    refused = sorted(m for m, r in results.items() if r != 0 and rates.get(m, 0.0) > 0.0)
    if refused:
        log.info("the vehicle refused to stream %s (%s)", ", ".join(refused),
                 ", ".join(f"{m}: {_result(results[m])}" for m in refused))
    return results


def _result(r: int | None) -> str:
    from rdv.mavlink.io import mavlink as mv

    if r is None:
        return "no answer"
    entry = mv.enums["MAV_RESULT"].get(r)
    return entry.name if entry is not None else str(r)
