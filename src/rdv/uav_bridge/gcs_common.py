"""What every ArduPilot vehicle answers the same way: ArduPilot's GCS library
(``libraries/GCS_MAVLink/GCS_Common.cpp``, ``GCS_Param.cpp``), as a mixin of
:class:`rdv.uav_bridge.vehicle.Vehicle` for the ArduPlane personality and the ArduCopter
and ArduRover ones to come. No sockets.

* COMMAND_LONG is run as COMMAND_INT (frame GLOBAL_RELATIVE_ALT, z = param7; a location
  command with no default frame is UNSUPPORTED), dispatched to the personality's table
  :attr:`GcsCommon.commands`; an unknown command is UNSUPPORTED; the COMMAND_ACK goes
  out before what the command asked for (``handle_command_long``,
  ``try_command_long_as_command_int``, ``handle_command_int_packet``).
* REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL,
  REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION; TIMESYNC;
  REQUEST_DATA_STREAM over the personality's stream groups (:attr:`GcsCommon.STREAM_GROUPS`,
  each with its ``SRn_`` parameter, ``GCS_MAVLink_Parameters.cpp``).
* A location's frame (``mavlink_coordinate_frame_to_location_alt_frame``): global,
  relative or terrain; any other is refused with "Unknown mavlink coordinate frame N".

Times are sim seconds; ``state`` is the SI :class:`rdv.uav_bridge.state.AircraftState`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.state import AircraftState

__all__ = ["ABSOLUTE_FRAMES", "RELATIVE_FRAMES", "TERRAIN_FRAMES", "GcsCommon"]

ABSOLUTE_FRAMES = (mv.MAV_FRAME_GLOBAL, mv.MAV_FRAME_GLOBAL_INT)
RELATIVE_FRAMES = (mv.MAV_FRAME_GLOBAL_RELATIVE_ALT, mv.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
TERRAIN_FRAMES = (mv.MAV_FRAME_GLOBAL_TERRAIN_ALT, mv.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
LOCATION_ALT_MAX_M = 83_000.0      # AP_Common/Location.h: LOCATION_ALT_MAX_M
MAX_INTERVAL_S = 60.0              # handle_command_set_message_interval: at most 60 s
TIMESYNC_PERIOD_S = 10.0           # the vehicle's own TIMESYNC requests (sporadic on SITL)

# Commands sent as COMMAND_LONG that carry a location but have no default frame
# (GCS_Common.cpp: command_long_stores_location / mav_frame_for_command_long).
INT_ONLY_COMMANDS = (mv.MAV_CMD_DO_REPOSITION,)


class GcsCommon:
    """The mixin (see the module docstring). The personality sets :attr:`commands`
    (MAV_CMD → handler ``(p, x, y, z, frame, msg, now_s, state) -> MAV_RESULT``), its
    stream groups, and :meth:`home`."""

    # REQUEST_DATA_STREAM group → (its SRn_ parameter suffix, its messages)
    STREAM_GROUPS: ClassVar[dict[int, tuple[str, tuple[int, ...]]]] = {}
    commands: dict[int, Any]
    _home: GeodeticPoint | None

    def gcs_handlers(self) -> dict[str, Any]:
        return {"COMMAND_LONG": self._on_command_long, "COMMAND_INT": self._on_command_int,
                "REQUEST_DATA_STREAM": self._on_request_data_stream,
                "TIMESYNC": self._on_timesync}

    def gcs_commands(self) -> dict[int, Any]:
        return {mv.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home_position,
                mv.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
                mv.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
                mv.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
                mv.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities}

    # ------------------------------------------------------------------ commands

    def _on_command_long(self, m: Any, now_s: float, state: AircraftState) -> None:
        if not self.for_us(m.target_system, m.target_component):
            return
        if m.command in INT_ONLY_COMMANDS:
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
        handler = self.commands.get(command)
        if handler is None:
            self.ack(command, mv.MAV_RESULT_UNSUPPORTED, m)
            return
        mark = len(self._outbox)
        result = handler(p, x, y, z, frame, m, now_s, state)
        # The COMMAND_ACK goes out first, what the command asked for next; its
        # STATUSTEXTs stay ahead of the ACK, as ArduPilot queues them at once.
        after = [r for r in self._outbox[mark:] if r.get_type() != "STATUSTEXT"]
        texts = [r for r in self._outbox[mark:] if r.get_type() == "STATUSTEXT"]
        del self._outbox[mark:]
        self._outbox.extend(texts)
        self.ack(command, result, m)
        self._outbox.extend(after)

    # ------------------------------------------------------------------ frames

    def alt_from_frame(self, frame: int, alt_m: float, *, say: bool = True) -> float | None:
        """Absolute altitude of a location altitude in ``frame`` (terrain = above home:
        the bridge's ground is flat at home's altitude), or None for another frame, with
        ArduPilot's "Unknown mavlink coordinate frame N"."""
        home = self._home
        if frame in ABSOLUTE_FRAMES:
            return alt_m
        if frame in RELATIVE_FRAMES or frame in TERRAIN_FRAMES:
            return alt_m + (home.alt_m if home is not None else 0.0)
        if say:
            self.statustext(mv.MAV_SEVERITY_INFO, f"Unknown mavlink coordinate frame {frame}")
        return None

    def location(self, x: float, y: float, z: float, frame: int, integer: bool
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
        if zero or not math.isfinite(z) or abs(z) > LOCATION_ALT_MAX_M:
            return None
        alt = self.alt_from_frame(frame, z)
        if alt is None:
            return None
        return GeodeticPoint(lat, lon, alt)

    # ------------------------------------------------------------------ the GCS commands

    def _cmd_get_home_position(self, p, x, y, z, frame, m, now_s, state) -> int:
        """FAILED without a home; else HOME_POSITION and GPS_GLOBAL_ORIGIN
        (``handle_command_get_home_position``)."""
        msg = self.home_position(now_s)
        if msg is None:
            return mv.MAV_RESULT_FAILED
        self.reply(msg)
        self.reply(self.gps_global_origin(now_s))
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``handle_command_request_message``: ACCEPTED and the message (HOME_POSITION
        before home, PARAM_VALUE with nothing queued: nothing); an id the vehicle has no
        message for: FAILED."""
        if not math.isfinite(p[0]) or p[0] != int(p[0]):
            return mv.MAV_RESULT_FAILED
        msg_id = int(p[0])
        if msg_id == mv.MAVLINK_MSG_ID_PARAM_VALUE:
            return mv.MAV_RESULT_ACCEPTED         # MSG_NEXT_PARAM: nothing queued
        if not self.produces(msg_id):
            return mv.MAV_RESULT_FAILED
        msg = self.encode(msg_id, now_s, state)
        if msg is not None:
            self.reply(msg)
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_set_message_interval(self, p, x, y, z, frame, m, now_s, state) -> int:
        """``handle_command_set_message_interval``: param2 µs (0 the default, −1 off,
        other negatives DENIED, > 60 s → 60 s); an id the vehicle has no message for:
        DENIED; faster than one flight-model step: that step."""
        if not (math.isfinite(p[0]) and math.isfinite(p[1])) or p[0] != int(p[0]):
            return mv.MAV_RESULT_DENIED
        msg_id, interval_us = int(p[0]), p[1]
        if not self.produces(msg_id):
            return mv.MAV_RESULT_DENIED
        if interval_us == 0.0:
            self.set_stream_interval(msg_id, self.default_interval_s(msg_id), now_s)
        elif interval_us == -1.0:
            self.set_stream_interval(msg_id, None, now_s)
        elif interval_us > 0.0:
            self.set_stream_interval(msg_id, min(interval_us * 1e-6, MAX_INTERVAL_S), now_s)
        else:
            return mv.MAV_RESULT_DENIED
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_get_message_interval(self, p, x, y, z, frame, m, now_s, state) -> int:
        """MESSAGE_INTERVAL (−1 not streaming); an id the vehicle has no message for:
        interval 0 and FAILED."""
        msg_id = int(p[0]) if math.isfinite(p[0]) else 0
        if not self.produces(msg_id):
            self.reply(self._mav.message_interval_encode(msg_id, 0))
            return mv.MAV_RESULT_FAILED
        iv = self.stream_interval(msg_id)
        self.reply(self._mav.message_interval_encode(msg_id, -1 if iv is None
                                                     else round(iv * 1e6)))
        return mv.MAV_RESULT_ACCEPTED

    def _cmd_request_capabilities(self, p, x, y, z, frame, m, now_s, state) -> int:
        """param1 must be 1, else FAILED (``handle_command_request_autopilot_capabilities``)."""
        if p[0] != 1.0:
            return mv.MAV_RESULT_FAILED
        self.reply(self.autopilot_version())
        return mv.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ streams, time

    def default_interval_s(self, msg_id: int) -> float | None:
        """A message's interval from its group's SRn_ rate (None: not streamed)."""
        for suffix, ids in self.STREAM_GROUPS.values():
            if msg_id in ids:
                hz = self.param(f"SR0_{suffix}")
                return 1.0 / hz if hz > 0 else None
        return self.fixed_interval_s(msg_id)

    def fixed_interval_s(self, msg_id: int) -> float | None:
        """The interval of a message outside the stream groups (HEARTBEAT)."""
        return 1.0 if msg_id == mv.MAVLINK_MSG_ID_HEARTBEAT else None

    def _on_request_data_stream(self, m: Any, now_s: float, state: AircraftState) -> None:
        """``GCS_Param.cpp: handle_request_data_stream``: a group's rate in Hz (start_stop 0:
        off), saved in its SRn_ parameter; MAV_DATA_STREAM_ALL sets every group."""
        if not self.for_us(m.target_system, m.target_component):
            return
        hz = float(m.req_message_rate) if m.start_stop else 0.0
        groups = (list(self.STREAM_GROUPS) if m.req_stream_id == mv.MAV_DATA_STREAM_ALL
                  else [m.req_stream_id])
        for group in groups:
            if group not in self.STREAM_GROUPS:
                continue
            suffix, ids = self.STREAM_GROUPS[group]
            self.params[self._param_by_name[f"SR0_{suffix}"]].value = float(min(int(hz), 50))
            for msg_id in ids:
                self.set_stream_interval(msg_id, 1.0 / hz if hz > 0 else None, now_s)

    def _on_timesync(self, m: Any, now_s: float, state: AircraftState) -> None:
        """A request (tc1 = 0) is answered with tc1 = the vehicle's time in ns and ts1
        echoed; a reply is not answered (``handle_timesync``)."""
        if m.tc1 == 0:
            self.reply(self._mav.timesync_encode(int(now_s * 1e9), m.ts1))

    def timesync_request(self, now_s: float, state: AircraftState) -> Any:
        """The vehicle's own TIMESYNC request (tc1 0, ts1 its time in ns)."""
        return self._mav.timesync_encode(0, int(now_s * 1e9))
