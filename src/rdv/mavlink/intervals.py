"""Ask for what you use: the telemetry streams a companion sets on its own link.

An ArduPilot link streams every message of its stream groups at the SRn_* rates (1 Hz
each by default): on ArduPlane 4.6.2 SITL's SERIAL1, 29 message types in MANUAL
(NAV_CONTROLLER_OUTPUT and POSITION_TARGET_GLOBAL_INT join them in flight), besides
HEARTBEAT, STATUSTEXT, ArduPilot's own TIMESYNC requests, and HOME_POSITION and
GPS_GLOBAL_ORIGIN when they are set. Every one costs decoding on a shared CPU and
bandwidth on a serial link, so the companion sets, with MAV_CMD_SET_MESSAGE_INTERVAL,
the interval of each message it uses and turns off (−1) every other message of the
groups that the vehicle sends (:data:`ARDUPILOT_STREAMS`: the STREAM_*_msgs tables of
``ArduPlane/GCS_Mavlink.cpp``, 4.6.2; on master they moved to
``libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp``. ``GCS_Common.cpp:
set_message_interval``: −1 stops a message, an id without an ap_message is DENIED). The
setting is per link (channel): a ground station on another port keeps its own streams.
After it, SITL sends this link only the messages asked for, HEARTBEAT, STATUSTEXT,
PARAM_VALUE when a parameter changes, TIMESYNC, COMMAND_ACK, and HOME_POSITION and
GPS_GLOBAL_ORIGIN when home is set (``tests/integration/agent/test_companion_sitl.py``).

A message a firmware does not have is refused (DENIED on SITL: MCU_STATUS,
HYGROMETER_SENSOR); it is not sent either.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping

from rdv.mavlink.link import CommandTimeout, VehicleLink

__all__ = ["ARDUPILOT_STREAMS", "EVENT_MESSAGES", "PROTOCOL_MESSAGES", "STREAM_MESSAGES",
           "Streams", "agent_streams"]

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
# ArduPilot's own TIMESYNC requests and parameter announcements; and home and the EKF
# origin, sent to every link whenever home is set (AP_AHRS.cpp: set_home: MSG_HOME,
# MSG_ORIGIN; at the first fix, and at arming).
PROTOCOL_MESSAGES = frozenset({"HEARTBEAT", "STATUSTEXT", "COMMAND_ACK", "TIMESYNC",
                               "PARAM_VALUE"})
EVENT_MESSAGES = frozenset({"HOME_POSITION", "GPS_GLOBAL_ORIGIN"})


STREAM_MESSAGES = frozenset(m for group in ARDUPILOT_STREAMS.values() for m in group)


def agent_streams(position_hz: float) -> dict[str, float]:
    """What the fixed-wing agent uses (Hz of the vehicle's clock): its position at the
    control rate; its airspeed and flight state a few times a second; what its position is
    gated on (fix, EKF, home) once a second or slower. (GPS_GLOBAL_ORIGIN is read too, as
    ArduPilot announces it when set; its interval is not set, since HOME_POSITION serves
    as the origin and the emulator has no such stream.)"""
    return {"GLOBAL_POSITION_INT": position_hz, "VFR_HUD": 2.0, "EXTENDED_SYS_STATE": 1.0,
            "GPS_RAW_INT": 1.0, "EKF_STATUS_REPORT": 1.0, "HOME_POSITION": 0.2}


class Streams:
    """The streams of one link: :meth:`set_up` sets the interval of each message of
    ``rates`` (Hz; ≤ 0: off) and turns off every message of :data:`STREAM_MESSAGES` that
    arrived meanwhile (the link's defaults) and is not in ``rates``; :meth:`watch`, after
    each poll, turns off one that appears later (NAV_CONTROLLER_OUTPUT when the vehicle
    leaves MANUAL, POSITION_TARGET_GLOBAL_INT in GUIDED), once per set-up. So nothing is
    asked of a vehicle about a message it does not have."""

    def __init__(self, link: VehicleLink, rates: Mapping[str, float]) -> None:
        self.link, self.rates = link, dict(rates)
        self.results: dict[str, int | None] = {}     # MAV_RESULT of each set (None: none)
        self.turned_off: set[str] = set()
        self._known = 0

    def set_up(self, listen_wall_s: float = 1.5) -> dict[str, int | None]:
        """Listen ``listen_wall_s`` (ArduPilot's default streams come at 1 Hz), then set
        the streams, one command at a time; returns each message's MAV_RESULT."""
        import time

        link = self.link
        self.turned_off.clear()
        deadline = time.monotonic() + listen_wall_s
        while time.monotonic() < deadline:
            link.poll(0.02)
            link.tick()
        self.results = {m: self._set(m, hz) for m, hz in self.rates.items()}
        self._turn_off_new(wait=True)
        refused = sorted(m for m, r in self.results.items()
                         if r != 0 and self.rates[m] > 0.0)
        if refused:
            log.info("the vehicle refused to stream %s", ", ".join(
                f"{m} ({_result(self.results[m])})" for m in refused))
        return self.results

    def accepted(self, message: str) -> bool:
        """Whether the vehicle accepted to stream ``message``."""
        return self.results.get(message) == 0

    def watch(self) -> None:
        """After a poll: turn off a stream message that appeared since (not waiting)."""
        if len(self.link.message_counts) != self._known:
            self._turn_off_new(wait=False)

    def _turn_off_new(self, *, wait: bool) -> None:
        counts = self.link.message_counts
        self._known = len(counts)
        for m in sorted(set(counts) & STREAM_MESSAGES - set(self.rates) - self.turned_off):
            self.turned_off.add(m)
            if wait:
                self._set(m, 0.0)
            else:
                from rdv.mavlink.io import mavlink as mv

                self.link.send_command(mv.MAV_CMD_SET_MESSAGE_INTERVAL,
                                       getattr(mv, f"MAVLINK_MSG_ID_{m}"), -1.0)

    def _set(self, message: str, hz: float) -> int | None:
        try:
            return self.link.set_message_interval(message, hz)
        except CommandTimeout:
            return None


def _result(r: int | None) -> str:
    from rdv.mavlink.io import mavlink as mv

    if r is None:
        return "no answer"
    entry = mv.enums["MAV_RESULT"].get(r)
    return entry.name if entry is not None else str(r)
