"""The MAVLink vehicle machinery every autopilot personality shares. No sockets, no physics.

A personality (:mod:`rdv.uav_bridge.arduplane`; the registry is
:mod:`rdv.uav_bridge.autopilots`) subclasses :class:`Vehicle` and decides what each
message and command *means*; this base class does what is the same whatever the
autopilot:

* the inbox: own echoes dropped, every message dispatched to the personality's handler
  for its type, and a message or field the personality does not act on counted **by
  name** in :attr:`VehicleCounters.ignored` (:meth:`Vehicle.ignore`); a handler that
  raises is counted, never fatal;
* the outbox: replies (to the sender) and STATUSTEXTs queued by the handlers, then the
  telemetry due (:meth:`Vehicle.outgoing`), each stream at its own interval of sim time
  (set per message by the personality's SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM);
* telemetry encoding from the SI :class:`rdv.uav_bridge.state.AircraftState`
  (:meth:`Vehicle.encode`): the messages every ArduPilot vehicle has
  (:mod:`rdv.uav_bridge.telemetry`) and the personality's own (:meth:`make_encoders`);
  the personality supplies the identity (HEARTBEAT, AUTOPILOT_VERSION);
* STATUSTEXT, in 50-character chunks when longer, as ArduPilot sends them;
* the parameter protocol over a typed table (:class:`Param`: MAV_PARAM_TYPE INT8 / INT16
  / INT32 / REAL32, values sent as floats, as ArduPilot's PARAM_FLOAT does);
* MAVLink FTP answered with a NAK (no files), so ground stations fall back to the
  parameter protocol at once.

Times are the bridge's sim time in seconds.
"""

from __future__ import annotations

import collections
import math
import struct
from dataclasses import dataclass, field
from typing import Any, ClassVar

from rdv.math.geodesy import GeodeticPoint, geodetic_to_ned
from rdv.mavlink import wire
from rdv.mavlink.io import mavlink as mv
from rdv.uav_bridge.inner_loops import Envelope
from rdv.uav_bridge.state import AircraftState, FlightTarget
from rdv.uav_bridge.telemetry import Encoder, common_encoders

__all__ = ["Param", "ParamError", "Vehicle", "VehicleConfig", "VehicleCounters"]

FTP_OP_ACK, FTP_OP_NAK, FTP_ERR_FILE_NOT_FOUND = 128, 129, 10
PARAM_INDEX_NONE = 65535     # PARAM_VALUE.param_index (uint16) of a reply by name: −1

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


class ParamError(ValueError):
    """A start-up parameter the personality does not have, or refuses."""


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The vehicle's MAVLink identity and set-up (seconds of sim time).

    ``params``: (NAME, value) pairs set before the first step (``rdv uav-bridge --param``).
    """

    system_id: int
    origin: GeodeticPoint                # local NED origin (LOCAL_POSITION_NED)
    cruise_airspeed_mps: float           # initial airspeed target, true airspeed
    component_id: int = 1
    min_interval_s: float = 1.0 / 120.0  # fastest stream: once per flight-model step
    params: tuple[tuple[str, float], ...] = ()


@dataclass(slots=True)
class VehicleCounters:
    """What the vehicle did with its input. ``ignored`` counts by name each message, or
    field of a message, that the vehicle received and did not act on (the names are the
    personality's, e.g. ``SET_POSITION_TARGET_LOCAL_NED.velocity``)."""

    commands_accepted: int = 0
    commands_refused: int = 0       # DENIED / FAILED / TEMPORARILY_REJECTED
    commands_unsupported: int = 0
    failsafe_entries: int = 0
    handler_errors: int = 0
    ignored: collections.Counter[str] = field(default_factory=collections.Counter)

    @property
    def ignored_total(self) -> int:
        return sum(self.ignored.values())

    def as_dict(self) -> dict[str, Any]:
        return {"commands_accepted": self.commands_accepted,
                "commands_refused": self.commands_refused,
                "commands_unsupported": self.commands_unsupported,
                "failsafe_entries": self.failsafe_entries,
                "handler_errors": self.handler_errors,
                "ignored_total": self.ignored_total,
                "ignored": dict(sorted(self.ignored.items()))}


@dataclass(slots=True)
class Param:
    """One parameter: its MAVLink type (MAV_PARAM_TYPE_*), value, and whether a ground
    station may set it (``lo``..``hi`` bound a settable value)."""

    name: str
    kind: int
    value: float
    writable: bool = False
    lo: float = -math.inf
    hi: float = math.inf


@dataclass(slots=True)
class _Streams:
    interval_s: dict[int, float | None] = field(default_factory=dict)
    next_due_s: dict[int, float] = field(default_factory=dict)
    first_due_s: float = 0.0         # the earliest next_due_s of a running stream


class Vehicle:
    """Base of the autopilot personalities (see the module docstring).

    ``mav`` is the pymavlink ``MAVLink`` object of the endpoint, used only to *encode*
    messages. A subclass sets :attr:`handlers` (message type → handler), the stream
    defaults (:meth:`default_interval_s`), the parameter table (:meth:`make_params`), its
    own telemetry (:meth:`make_encoders`), and implements :meth:`control_target`,
    :meth:`heartbeat`, :meth:`autopilot_version` and :meth:`home`.
    """

    NAME: ClassVar[str] = "?"

    def __init__(self, cfg: VehicleConfig, mav: Any, envelope: Envelope,
                 state: AircraftState) -> None:
        self.cfg = cfg
        self._mav = mav
        self.envelope = envelope
        self.counters = VehicleCounters()
        self.link_counters: Any = None     # the endpoint's LinkCounters, for SYS_STATUS
        self.armed = True
        self.failsafe = False
        self.last_rx_s = -math.inf
        self._outbox: list[Any] = []
        self._statustext_id = 0
        self._streams = _Streams()
        self.encoders: dict[int, Encoder] = {**common_encoders(self), **self.make_encoders()}
        self.handlers: dict[str, Any] = {
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
        }
        self.params: list[Param] = self.make_params()
        self._param_by_name = {p.name: i for i, p in enumerate(self.params)}
        for name, value in cfg.params:
            i = self._param_by_name.get(name)
            if i is None:
                raise ParamError(f"no parameter {name!r}")
            p = self.params[i]
            if not (p.writable and p.lo <= value <= p.hi):
                raise ParamError(f"{name} cannot be set to {value:g}"
                                 + (f" (range {p.lo:g}..{p.hi:g})" if p.writable
                                    else " (read-only)"))
            p.value = _typed(p.kind, value)
        for msg_id in (mv.MAVLINK_MSG_ID_HEARTBEAT, *self.encoders):
            self._streams.interval_s[msg_id] = self.default_interval_s(msg_id)
            self._streams.next_due_s[msg_id] = 0.0

    # ================================================================== subclass API

    def make_params(self) -> list[Param]:
        return []

    def make_encoders(self) -> dict[int, Encoder]:
        """The personality's own telemetry encoders (added to
        :func:`rdv.uav_bridge.telemetry.common_encoders`)."""
        return {}

    def param(self, name: str) -> float:
        return self.params[self._param_by_name[name]].value

    def control_target(self, now_s: float, state: AircraftState) -> FlightTarget:
        raise NotImplementedError

    def heartbeat(self) -> Any:
        raise NotImplementedError

    def autopilot_version(self) -> Any:
        raise NotImplementedError

    def home(self) -> GeodeticPoint | None:
        return None

    def on_param_set(self, p: Param, now_s: float) -> None:
        """Called after a ground station set ``p`` (the personality may react)."""

    # ================================================================== input

    def handle(self, msg: Any, now_s: float, state: AircraftState) -> None:
        """Digest one received message; replies go to the outbox (see :meth:`outgoing`)."""
        if (msg.get_srcSystem() == self.cfg.system_id
                and msg.get_srcComponent() == self.cfg.component_id):
            return  # our own echo
        self.last_rx_s = now_s
        kind = msg.get_type()
        handler = self.handlers.get(kind)
        if handler is None:
            self.ignore(kind)
            return
        try:
            handler(msg, now_s, state)
        except Exception as err:  # a bad message must never stop the vehicle
            self.counters.handler_errors += 1
            self.statustext(mv.MAV_SEVERITY_ERROR, f"bad {kind}: {err}"[:50])

    def ignore(self, name: str) -> None:
        """Count a message (or ``MESSAGE.field``) received and not acted on."""
        self.counters.ignored[name] += 1

    def for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.cfg.system_id):
            return False
        return target_component is None or target_component in (0, self.cfg.component_id)

    def ack(self, command: int, result: int, m: Any) -> None:
        """Queue COMMAND_ACK {command, result, progress 0, result_param2 0, target =
        the sender} and count the result."""
        c = self.counters
        if result == mv.MAV_RESULT_ACCEPTED:
            c.commands_accepted += 1
        elif result == mv.MAV_RESULT_UNSUPPORTED:
            c.commands_unsupported += 1
        else:
            c.commands_refused += 1
        self._outbox.append(self._mav.command_ack_encode(
            command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def reply(self, msg: Any) -> None:
        self._outbox.append(msg)

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT; a text longer than 50 characters goes in chunks of 50 with
        one id and chunk_seq 0, 1, ... (``GCS_Common.cpp: GCS::send_textv``, MAVLink 2)."""
        raw = text.encode()[:250]
        if len(raw) <= 50:
            self._outbox.append(self._mav.statustext_encode(severity, raw))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        for seq, i in enumerate(range(0, len(raw), 50)):
            self._outbox.append(self._mav.statustext_encode(severity, raw[i:i + 50],
                                                            self._statustext_id, seq))

    # ------------------------------------------------------------------ streams

    def default_interval_s(self, msg_id: int) -> float | None:
        """A stream's interval at start and after SET_MESSAGE_INTERVAL 0 (None: off)."""
        return None

    def set_stream_interval(self, msg_id: int, interval_s: float | None, now_s: float) -> None:
        """Stream ``msg_id`` every ``interval_s`` (None: stop), from ``now_s`` on."""
        self._streams.interval_s[msg_id] = (None if interval_s is None
                                            else max(interval_s, self.cfg.min_interval_s))
        self._streams.next_due_s[msg_id] = now_s
        self._streams.first_due_s = min(self._streams.first_due_s, now_s)

    def stream_interval(self, msg_id: int) -> float | None:
        return self._streams.interval_s.get(msg_id)


    # ------------------------------------------------------------------ params

    def param_value_msg(self, index: int, reply_index: int | None = None) -> Any:
        p = self.params[index]
        return self._mav.param_value_encode(
            p.name.encode(), float(p.value), p.kind, len(self.params),
            index if reply_index is None else reply_index)

    def _on_param_request_list(self, m: Any, now_s: float, state: AircraftState) -> None:
        if self.for_us(m.target_system, m.target_component):
            self._outbox.extend(self.param_value_msg(i) for i in range(len(self.params)))

    def _param_index(self, param_id: Any) -> int | None:
        name = param_id.decode(errors="replace") if isinstance(param_id, bytes) else param_id
        return self._param_by_name.get(str(name).rstrip("\x00"))

    def _on_param_request_read(self, m: Any, now_s: float, state: AircraftState) -> None:
        """By index (the reply echoes it) or, with index −1, by name (the reply's index is
        −1, i.e. 65535); an unknown one gets no reply at all (GCS_Param.cpp:
        GCS_MAVLINK::handle_param_request_read, param_io_timer)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        if m.param_index >= 0:
            if m.param_index < len(self.params):
                self._outbox.append(self.param_value_msg(m.param_index))
            else:
                self.ignore("PARAM_REQUEST_READ.unknown")
            return
        i = self._param_index(m.param_id)
        if i is None:
            self.ignore("PARAM_REQUEST_READ.unknown")
        else:
            self._outbox.append(self.param_value_msg(i, PARAM_INDEX_NONE))

    def _on_param_set(self, m: Any, now_s: float, state: AircraftState) -> None:
        """Unknown name or a non-finite value: silently ignored; read-only (or out of the
        bridge's range): "Param write denied" and the old value; else set, and the new
        value sent with index −1 (GCS_Param.cpp: GCS_MAVLINK::handle_param_set)."""
        if not self.for_us(m.target_system, m.target_component):
            return
        i = self._param_index(m.param_id)
        if i is None or not math.isfinite(m.param_value):
            self.ignore("PARAM_SET.unknown" if i is None else "PARAM_SET.value")
            return
        p = self.params[i]
        if not (p.writable and p.lo <= m.param_value <= p.hi):
            self.statustext(mv.MAV_SEVERITY_WARNING, "Param write denied")
        else:
            p.value = _typed(p.kind, m.param_value)
            self.on_param_set(p, now_s)
        self._outbox.append(self.param_value_msg(i, PARAM_INDEX_NONE))

    def _on_ftp(self, m: Any, now_s: float, state: AircraftState) -> None:
        """MAVLink FTP is not served: NAK every request (FileNotFound), so clients such as
        MAVProxy fall back to the parameter protocol at once instead of timing out."""
        if not self.for_us(m.target_system, m.target_component):
            return
        req = bytes(m.payload[:12]).ljust(12, b"\x00")
        seq, session, opcode, _size, _req, _burst, _pad, _offset = struct.unpack("<HBBBBBBI", req)
        if opcode == FTP_OP_NAK or opcode == FTP_OP_ACK:
            return
        reply = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_OP_NAK, 1, opcode,
                            0, 0, 0) + bytes([FTP_ERR_FILE_NOT_FOUND])
        self._outbox.append(self._mav.file_transfer_protocol_encode(
            0, m.get_srcSystem(), m.get_srcComponent(), list(reply.ljust(251, b"\x00"))))

    # ================================================================== output

    def replies(self) -> list[Any]:
        """Replies and STATUSTEXTs queued by :meth:`handle` (sent to the requester)."""
        out, self._outbox = self._outbox, []
        return out

    def outgoing(self, now_s: float, state: AircraftState) -> list[Any]:
        """Replies and STATUSTEXTs queued since the last call, then telemetry now due."""
        out, self._outbox = self._outbox, []
        st = self._streams
        if now_s < st.first_due_s - 1e-6:        # nothing due this step (most steps)
            return out
        first = math.inf
        for msg_id, iv in st.interval_s.items():
            if iv is None:
                continue
            if now_s >= st.next_due_s[msg_id] - 1e-6:   # float slack
                msg = self.encode(msg_id, now_s, state)
                if msg is not None:
                    out.append(msg)
                nxt = st.next_due_s[msg_id] + iv
                st.next_due_s[msg_id] = nxt if nxt > now_s else now_s + iv
            first = min(first, st.next_due_s[msg_id])
        st.first_due_s = first
        return out

    def encode(self, msg_id: int, now_s: float, s: AircraftState) -> Any | None:
        """One message of the given id, or None if the vehicle has no such message (or,
        HOME_POSITION, no home yet)."""
        if msg_id == mv.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        encoder = self.encoders.get(msg_id)
        return None if encoder is None else encoder(now_s, s)

    def produces(self, msg_id: int) -> bool:
        """Whether the vehicle has message ``msg_id`` to send at all."""
        return msg_id == mv.MAVLINK_MSG_ID_HEARTBEAT or msg_id in self.encoders

    def gps_global_origin(self, now_s: float) -> Any:
        """GPS_GLOBAL_ORIGIN: the EKF's origin, here the local frame's (``--origin``)."""
        o = self.cfg.origin
        return self._mav.gps_global_origin_encode(wire.deg_e7(o.lat_rad), wire.deg_e7(o.lon_rad),
                                                  wire.mm_int32(o.alt_m), int(now_s * 1e6))

    def home_position(self, now_s: float) -> Any | None:
        """HOME_POSITION: lat, lon, alt (mm AMSL), x/y/z = home in the local NED frame of
        the origin, q and approach unknown (NaN/0) (GCS_Common.cpp:
        GCS_MAVLINK::send_home_position); None while there is no home."""
        h = self.home()
        if h is None:
            return None
        n, e, d = geodetic_to_ned(h.lat_rad, h.lon_rad, h.alt_m, self.cfg.origin)
        nan = math.nan
        return self._mav.home_position_encode(
            wire.deg_e7(h.lat_rad), wire.deg_e7(h.lon_rad), wire.mm_int32(h.alt_m), n, e, d,
            (nan, nan, nan, nan), 0.0, 0.0, 0.0, int(now_s * 1e6))

    def sys_status(self) -> Any:
        """SYS_STATUS: sensors present/enabled/healthy, ``errors_comm`` = packets the
        endpoint dropped (bad CRC, garbage, signing), ``drop_rate_comm`` their share
        (centi-percent), ``errors_count3`` = messages and fields received and not acted on
        (:attr:`VehicleCounters.ignored`); the other error counts are 0."""
        enabled = _SENSORS | (_CONTROLS if self.armed else 0)
        # Health: 1 = no error. There is no geofence, so it is never breached (ground
        # stations such as MAVProxy read a clear GEOFENCE health bit as a breach).
        health = _SENSORS | _CONTROLS | mv.MAV_SYS_STATUS_GEOFENCE
        lc = self.link_counters
        dropped = lc.dropped if lc is not None else 0
        total = (lc.messages + dropped) if lc is not None else 0
        drop_rate = round(10000.0 * dropped / total) if total else 0
        u16 = wire.UINT16_MAX
        return self._mav.sys_status_encode(
            _SENSORS | _CONTROLS, enabled, health, 0, u16, -1, -1,
            min(drop_rate, 10000), min(dropped, u16), 0, 0,
            min(self.counters.ignored_total, u16), 0)


def _typed(kind: int, value: float) -> float:
    """A value as the parameter's type holds it (integers truncated, as a C cast)."""
    if kind in (mv.MAV_PARAM_TYPE_INT8, mv.MAV_PARAM_TYPE_INT16, mv.MAV_PARAM_TYPE_INT32,
                mv.MAV_PARAM_TYPE_UINT8, mv.MAV_PARAM_TYPE_UINT16, mv.MAV_PARAM_TYPE_UINT32):
        return float(int(value))
    return float(value)
