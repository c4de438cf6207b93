"""Companion-computer side of the MAVLink link: what a fixed-wing agent uses to fly.

:class:`VehicleLink` talks to one vehicle (the bridge, or a real autopilot speaking the
same messages) the way a companion computer talks to its flight controller:

1. connect (``udpin:`` to listen for a vehicle that sends to us, ``udpout:`` to reach one
   that listens) and :meth:`~VehicleLink.wait_heartbeat` for the autopilot (component 1);
2. :meth:`~VehicleLink.set_message_interval` for the telemetry it needs;
3. :meth:`~VehicleLink.arm` and :meth:`~VehicleLink.set_mode` (an ArduPlane mode name);
4. fly it as ArduPlane honours in GUIDED: :meth:`~VehicleLink.reposition` (fly to a point
   and loiter it; sent without waiting, its COMMAND_ACKs counted in
   :attr:`~VehicleLink.ack_counts`), :meth:`~VehicleLink.guided_change_speed` and
   :meth:`~VehicleLink.guided_change_altitude`, or a streamed
   :meth:`~VehicleLink.set_attitude` (re-sent by :meth:`~VehicleLink.tick` at
   ``setpoint_rate_hz``; ArduPlane drops an attitude 3 s old); call
   :meth:`~VehicleLink.tick` often: it also sends the companion's HEARTBEAT at 1 Hz;
5. read :attr:`~VehicleLink.telemetry` (:class:`rdv.mavlink.telemetry.Telemetry`),
   always in SI: geodetic position, the position in a local NED/ENU frame at a geodetic
   ``origin`` (the swarm's), velocity, attitude, airspeed, mode, armed and failsafe state
   (HEARTBEAT ``MAV_STATE_CRITICAL``), the autopilot and vehicle type its HEARTBEAT
   names, the GPS fix, EKF flags, origin, home, landed state and parameters read;
6. :meth:`~VehicleLink.sync_clock` now and then: TIMESYNC, whose answers map the
   vehicle's time onto ours (:attr:`~VehicleLink.clock`,
   :class:`rdv.mavlink.timesync.VehicleClock`); :meth:`~VehicleLink.request_param` and
   :meth:`~VehicleLink.set_param` for the parameter protocol.

Time base: by default the setpoint stream runs on the *vehicle's* clock (the
``time_boot_ms`` of its telemetry), so its rate holds in sim time whatever the bridge's
speed-up; an agent on the swarm clock passes ``now_s`` to :meth:`~VehicleLink.tick`.
Command round trips (waiting for COMMAND_ACK) use wall time, and keep streaming meanwhile.

Everything MAVLink-specific goes through :mod:`rdv.mavlink.io` (the pymavlink
adapter) and :mod:`rdv.mavlink.wire` (unit scalings).
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink import wire
from rdv.mavlink.io import MavEndpoint
from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.protocol import (
    ATTITUDE_IGNORE,
    FLYING_COMMANDS,
    FORCE_DISARM_MAGIC,
    MODES,
    THROTTLE_IGNORE,
)
from rdv.mavlink.telemetry import Telemetry, digest
from rdv.mavlink.timesync import VehicleClock

__all__ = ["CommandTimeout", "Telemetry", "VehicleLink", "describe_vehicle", "flies_arduplane"]
# Telemetry lives in rdv.mavlink.telemetry; it is re-exported here.

# SET_ATTITUDE_TARGET type_mask as ArduPlane reads it (GCS_MAVLink_Plane.cpp:
# handle_set_attitude_target): with ATTITUDE_IGNORE set, a clear body-rate bit selects
# that Euler angle of q (the rate itself is never flown).
_ATT_PITCH_RATE = mv.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
_ATT_YAW_RATE = mv.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE


def flies_arduplane(t: Telemetry) -> bool:
    """Whether the HEARTBEAT names an ArduPilot fixed wing (ArduPlane)."""
    return (t.autopilot == mv.MAV_AUTOPILOT_ARDUPILOTMEGA
            and t.vehicle_type == mv.MAV_TYPE_FIXED_WING)


def describe_vehicle(t: Telemetry) -> str:
    """"MAV_AUTOPILOT_PX4 MAV_TYPE_QUADROTOR" from the HEARTBEAT's autopilot and type."""
    def name(enum: str, value: int | None) -> str:
        entry = mv.enums[enum].get(value) if value is not None else None
        return entry.name if entry is not None else f"{enum}({value})"
    return f"{name('MAV_AUTOPILOT', t.autopilot)} {name('MAV_TYPE', t.vehicle_type)}"


class CommandTimeout(TimeoutError):
    """No COMMAND_ACK arrived for a command after all retries."""


class VehicleLink:
    """A companion computer's MAVLink client for one vehicle (see the module docstring)."""

    def __init__(self, url: str, *, signing_key: bytes | None = None,
                 source_system: int = 255, source_component: int = 191,
                 origin: GeodeticPoint | None = None, setpoint_rate_hz: float = 20.0,
                 heartbeat_rate_hz: float = 1.0,
                 wall: Callable[[], float] = time.monotonic) -> None:
        if not setpoint_rate_hz >= 10.0:
            raise ValueError("setpoint_rate_hz must be ≥ 10 (offboard streams need it)")
        self.endpoint = MavEndpoint(url, source_system=source_system,
                                    source_component=source_component,
                                    signing_key=signing_key)
        self.mav = self.endpoint.mav
        self.origin = origin
        self.target_system: int | None = None
        self.target_component = 1
        self.telemetry = Telemetry()
        self.statustexts: collections.deque[tuple[int, str]] = collections.deque(maxlen=200)
        self.statustexts_total = 0            # ever received (the deque keeps the last 200)
        self.autopilot_version: Any = None
        self.last_message: dict[str, Any] = {}
        self.message_counts: collections.Counter[str] = collections.Counter()
        self._acks: dict[int, Any] = {}
        self.ack_counts: collections.Counter[tuple[int, int]] = collections.Counter()
        self.commands_sent: collections.Counter[int] = collections.Counter()
        self._wall = wall
        self.setpoint_rate_hz = setpoint_rate_hz
        self._setpoint_period_s = 1.0 / setpoint_rate_hz
        self._heartbeat_period_s = 1.0 / heartbeat_rate_hz
        self._setpoint: Callable[[int], Any] | None = None
        self._next_setpoint_s = -math.inf
        self._next_heartbeat_s = -math.inf
        self._last_tick_s: float | None = None
        self.setpoints_sent = 0
        self.clock = VehicleClock()           # the vehicle's time ↔ our wall time

    # ------------------------------------------------------------------ receive

    def poll(self, timeout_s: float = 0.0) -> int:
        """Receive and digest what is queued (waiting up to ``timeout_s``); returns count."""
        msgs = self.endpoint.recv(timeout_s)
        for m in msgs:
            self._digest(m)
        return len(msgs)

    def _digest(self, m: Any) -> None:
        kind = m.get_type()
        self.message_counts[kind] += 1
        self.last_message[kind] = m
        src_sys, src_comp = m.get_srcSystem(), m.get_srcComponent()
        if kind == "HEARTBEAT":
            if src_comp != self.target_component or m.type == mv.MAV_TYPE_GCS:
                return
            if self.target_system is None:
                self.target_system = src_sys
            if src_sys != self.target_system:
                return
        elif self.target_system is not None and src_sys != self.target_system:
            return
        if kind == "GLOBAL_POSITION_INT" and self.origin is None and (m.lat or m.lon):
            # No origin given: the first fix (not the 0/0 sent before one), at 0 m.
            self.origin = GeodeticPoint(wire.from_deg_e7(m.lat), wire.from_deg_e7(m.lon), 0.0)
        if kind == "STATUSTEXT":
            text = m.text.decode(errors="replace") if isinstance(m.text, bytes) else m.text
            self.statustexts.append((int(m.severity), str(text).rstrip("\x00")))
            self.statustexts_total += 1
        elif kind == "COMMAND_ACK":
            self._acks[int(m.command)] = m
            self.ack_counts[(int(m.command), int(m.result))] += 1
        elif kind == "AUTOPILOT_VERSION":
            self.autopilot_version = m
        elif kind == "TIMESYNC":
            self.clock.on_timesync(int(m.tc1), int(m.ts1), self._wall())
        else:
            digest(self.telemetry, kind, m, self.origin)

    def snapshot(self) -> Telemetry:
        """A copy of the latest telemetry (the live object changes on every poll)."""
        return replace(self.telemetry)

    def wait_heartbeat(self, timeout_s: float = 10.0) -> int:
        """Wait (wall time) for the autopilot's HEARTBEAT; returns its system id."""
        deadline = self._wall() + timeout_s
        while self._wall() < deadline:
            self._send_heartbeat()          # a udpin vehicle learns us from this
            end = min(deadline, self._wall() + 0.2)
            while self._wall() < end:
                self.poll(max(0.0, min(0.05, end - self._wall())))
                if self.target_system is not None and self.telemetry.mode is not None:
                    return self.target_system
        raise TimeoutError(f"no autopilot heartbeat on {self.endpoint.url} in {timeout_s} s")

    def wait_for(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> bool:
        """Poll (and keep streaming) until ``predicate(telemetry)`` or the wall deadline."""
        deadline = self._wall() + timeout_s
        while self._wall() < deadline:
            self.poll(0.005)
            self.tick()
            if predicate(self.telemetry):
                return True
        return False

    # ------------------------------------------------------------------ commands

    def _require_target(self) -> int:
        if self.target_system is None:
            raise RuntimeError("no vehicle yet: call wait_heartbeat() first")
        return self.target_system

    def command(self, command: int, *params: float, timeout_s: float = 1.0, retries: int = 3
                ) -> int:
        """COMMAND_LONG; returns the MAV_RESULT of its COMMAND_ACK (retransmits on silence)."""
        sysid = self._require_target()
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise ValueError("a COMMAND_LONG has at most 7 parameters")
        return self._until_acked(command, lambda confirmation: self.mav.command_long_encode(
            sysid, self.target_component, command, confirmation, *p), timeout_s, retries)

    def command_int(self, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                    p4: float = 0.0, x: int = 0, y: int = 0, z: float = 0.0, *,
                    frame: int = 0, timeout_s: float = 1.0, retries: int = 3) -> int:
        """COMMAND_INT; returns the MAV_RESULT of its COMMAND_ACK."""
        sysid = self._require_target()
        return self._until_acked(command, lambda _: self.mav.command_int_encode(
            sysid, self.target_component, frame, command, 0, 0, p1, p2, p3, p4, x, y, z),
            timeout_s, retries)

    def _until_acked(self, command: int, make: Callable[[int], Any], timeout_s: float,
                     retries: int) -> int:
        """Send ``make(attempt)`` until a COMMAND_ACK for ``command`` comes (streaming on
        meanwhile), at most ``retries`` times, ``timeout_s`` of wall time each."""
        for attempt in range(retries):
            self._acks.pop(command, None)
            self.commands_sent[command] += 1
            self.endpoint.send(make(attempt))
            deadline = self._wall() + timeout_s
            while self._wall() < deadline:
                self.poll(0.005)
                self.tick()
                ack = self._acks.pop(command, None)
                if ack is not None:
                    return int(ack.result)
        raise CommandTimeout(f"no COMMAND_ACK for command {command}")

    def send_command(self, command: int, *params: float) -> None:
        """COMMAND_LONG without waiting: its COMMAND_ACK is counted in :attr:`ack_counts`."""
        sysid = self._require_target()
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.commands_sent[command] += 1
        self.endpoint.send(self.mav.command_long_encode(sysid, self.target_component, command,
                                                        0, *p))

    def refused(self, commands: tuple[int, ...] = FLYING_COMMANDS) -> int:
        """How many COMMAND_ACKs of ``commands`` said anything but ACCEPTED."""
        return sum(n for (cmd, result), n in self.ack_counts.items()
                   if cmd in commands and result != mv.MAV_RESULT_ACCEPTED)

    def send_command_int(self, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                         p4: float = 0.0, x: int = 0, y: int = 0, z: float = 0.0, *,
                         frame: int = 0) -> None:
        """COMMAND_INT without waiting: its COMMAND_ACK is counted in :attr:`ack_counts`."""
        sysid = self._require_target()
        self.commands_sent[command] += 1
        self.endpoint.send(self.mav.command_int_encode(
            sysid, self.target_component, frame, command, 0, 0, p1, p2, p3, p4, x, y, z))

    def reposition(self, lat_rad: float, lon_rad: float, alt_m: float, *, radius_m: float,
                   ccw: bool, change_mode: bool) -> None:
        """MAV_CMD_DO_REPOSITION (COMMAND_INT, MAV_FRAME_GLOBAL: alt_m above MSL), sent
        without waiting: fly to the point and loiter it at ``radius_m``; ArduPlane reads
        the direction from param4 (≠ 0: counter-clockwise) and switches to GUIDED only
        with ``change_mode`` (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE); otherwise it answers
        FAILED unless already in GUIDED. param1 (ground speed) is left 0: unused."""
        flags = mv.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE if change_mode else 0
        self.send_command_int(mv.MAV_CMD_DO_REPOSITION, 0.0, float(flags), float(radius_m),
                              1.0 if ccw else 0.0, wire.deg_e7(lat_rad), wire.deg_e7(lon_rad),
                              float(alt_m), frame=mv.MAV_FRAME_GLOBAL)

    def guided_change_speed(self, airspeed_mps: float, accel_mps2: float = 0.0, *,
                            wait: bool = True) -> int | None:
        """MAV_CMD_GUIDED_CHANGE_SPEED: the airspeed (EAS, m/s) GUIDED flies until the next
        mode change; ``accel_mps2`` 0 = at once. Its MAV_RESULT, or None with
        ``wait=False`` (the ACK is then counted in :attr:`ack_counts`)."""
        params = (mv.SPEED_TYPE_AIRSPEED, airspeed_mps, accel_mps2)
        if not wait:
            self.send_command(mv.MAV_CMD_GUIDED_CHANGE_SPEED, *params)
            return None
        return self.command(mv.MAV_CMD_GUIDED_CHANGE_SPEED, *params)

    def guided_change_altitude(self, alt_m: float, rate_mps: float = 0.0, *,
                               wait: bool = True) -> int | None:
        """MAV_CMD_GUIDED_CHANGE_ALTITUDE (COMMAND_INT, MAV_FRAME_GLOBAL: above MSL) held
        until the next mode change; ``rate_mps`` 0 = the fastest. As
        :meth:`guided_change_speed` for ``wait``."""
        args = (mv.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0.0, 0.0, rate_mps)
        if not wait:
            self.send_command_int(*args, z=float(alt_m), frame=mv.MAV_FRAME_GLOBAL)
            return None
        return self.command_int(*args, z=float(alt_m), frame=mv.MAV_FRAME_GLOBAL)

    def set_message_interval(self, message: int | str, rate_hz: float) -> int:
        """Ask for ``message`` (id or name) at ``rate_hz`` (0 → off)."""
        msg_id = message if isinstance(message, int) else getattr(
            mv, f"MAVLINK_MSG_ID_{message.upper()}")
        interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command(mv.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def sync_clock(self) -> bool:
        """Send a TIMESYNC request if one is due (:class:`~rdv.mavlink.timesync.
        VehicleClock`: a few at first, then every 2 s of wall time); True if sent."""
        ts1 = self.clock.request(self._wall())
        if ts1 is None or self.target_system is None:
            return False
        self.endpoint.send(self.mav.timesync_encode(0, ts1))
        return True

    def request_param(self, name: str) -> None:
        """PARAM_REQUEST_READ by name, without waiting: its PARAM_VALUE lands in
        ``telemetry.params``."""
        sysid = self._require_target()
        self.endpoint.send(self.mav.param_request_read_encode(
            sysid, self.target_component, name.encode(), -1))

    def set_param(self, name: str, value: float, *, timeout_s: float = 1.0,
                  retries: int = 3) -> bool:
        """PARAM_SET (as a float, MAV_PARAM_TYPE_REAL32, as ArduPilot reads any type) until
        the vehicle's PARAM_VALUE echoes the value; False if it never does."""
        sysid = self._require_target()
        params = self.telemetry.params
        for _ in range(retries):
            params.pop(name, None)
            self.endpoint.send(self.mav.param_set_encode(
                sysid, self.target_component, name.encode(), float(value),
                mv.MAV_PARAM_TYPE_REAL32))
            deadline = self._wall() + timeout_s
            while self._wall() < deadline:
                self.poll(0.005)
                self.tick()
                got = params.get(name)
                if got is not None:
                    return math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6)
        return False

    def request_message(self, message: int | str) -> int:
        msg_id = message if isinstance(message, int) else getattr(
            mv, f"MAVLINK_MSG_ID_{message.upper()}")
        return self.command(mv.MAV_CMD_REQUEST_MESSAGE, msg_id)

    def arm(self) -> int:
        return self.command(mv.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, *, force: bool = False) -> int:
        return self.command(mv.MAV_CMD_COMPONENT_ARM_DISARM, 0.0,
                            float(FORCE_DISARM_MAGIC) if force else 0.0)

    def set_mode(self, mode: str | int, *, wait: bool = True) -> int | None:
        """MAV_CMD_DO_SET_MODE with an ArduPlane custom mode ("GUIDED", "LOITER", ... or a
        number); its MAV_RESULT, or None with ``wait=False`` (see :meth:`send_command`)."""
        number = MODES[mode.upper()] if isinstance(mode, str) else int(mode)
        if not wait:
            self.send_command(mv.MAV_CMD_DO_SET_MODE, mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              number)
            return None
        return self.command(mv.MAV_CMD_DO_SET_MODE, mv.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                            number)

    def set_speed(self, speed_mps: float, *, ground: bool = False) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: equivalent airspeed (default) or ground speed."""
        kind = mv.SPEED_TYPE_GROUNDSPEED if ground else mv.SPEED_TYPE_AIRSPEED
        return self.command(mv.MAV_CMD_DO_CHANGE_SPEED, kind, speed_mps, -1.0)

    # ------------------------------------------------------------------ setpoints

    def set_attitude(self, roll_rad: float, pitch_rad: float | None = None,
                     throttle: float | None = None) -> None:
        """Stream SET_ATTITUDE_TARGET as ArduPlane reads it: the bank (always), the pitch
        attitude if given (else ArduPlane's altitude hold), the throttle 0..1 if given (else
        its autothrottle); yaw never. Sent now and then on every tick at the set-point
        rate (ArduPlane drops each axis 3 s after its last set-point)."""
        q = wire.quaternion_from_euler(roll_rad, 0.0 if pitch_rad is None else pitch_rad, 0.0)
        mask = (ATTITUDE_IGNORE | _ATT_YAW_RATE
                | (_ATT_PITCH_RATE if pitch_rad is None else 0)
                | (THROTTLE_IGNORE if throttle is None else 0))
        thrust = 0.0 if throttle is None else float(throttle)

        def make(sysid: int) -> Any:
            return self.mav.set_attitude_target_encode(self._time_ms(), sysid,
                                                       self.target_component, mask, q,
                                                       0.0, 0.0, 0.0, thrust)
        self._set_stream(make)

    def stop_setpoints(self) -> None:
        """Stop streaming (ArduPlane goes back to its guided loiter 3 s later)."""
        self._setpoint = None

    def _set_stream(self, make: Callable[[int], Any]) -> None:
        self._setpoint = make
        self._next_setpoint_s = -math.inf
        self.tick()

    def _time_ms(self) -> int:
        t = self.telemetry.vehicle_time_s
        return int((t if t is not None else self._wall()) * 1000.0) & 0xFFFFFFFF

    def _send_heartbeat(self) -> None:
        self.endpoint.send(self.mav.heartbeat_encode(
            mv.MAV_TYPE_ONBOARD_CONTROLLER, mv.MAV_AUTOPILOT_INVALID, 0, 0,
            mv.MAV_STATE_ACTIVE, 3))

    def tick(self, now_s: float | None = None) -> None:
        """Send the HEARTBEAT and the current setpoint if due at ``now_s``.

        ``now_s`` defaults to the vehicle's clock (its latest telemetry time), or wall time
        before any telemetry. A clock that jumps backwards resets the schedule.
        """
        if now_s is None:
            now_s = self.telemetry.vehicle_time_s
            if now_s is None:
                now_s = self._wall()
        if self._last_tick_s is not None and now_s < self._last_tick_s:
            self._next_setpoint_s = self._next_heartbeat_s = -math.inf
        self._last_tick_s = now_s
        if now_s >= self._next_heartbeat_s:
            self._send_heartbeat()
            self._next_heartbeat_s = now_s + self._heartbeat_period_s
        if (self._setpoint is not None and self.target_system is not None
                and now_s >= self._next_setpoint_s):
            self.endpoint.send(self._setpoint(self.target_system))
            self.setpoints_sent += 1
            nxt = self._next_setpoint_s + self._setpoint_period_s
            self._next_setpoint_s = nxt if nxt > now_s else now_s + self._setpoint_period_s

    def close(self) -> None:
        self.endpoint.close()
