"""The messages between processes: typed, frozen dataclasses.

Every message carries its schema version (``VERSION``, checked on decode), the sender
id ``src`` (an agent id ≥ 0, or WORLD_ID / TOOL_ID), a sequence number ``seq`` (per
sender and key, from 0) and the sim time ``t`` in seconds at which it was produced.
Vectors are tuples of floats in SI units (metres, m/s, radians). Encoding lives in
:mod:`rdv.comms.codec`; nothing here does I/O.

Limits (``MAX_*``) are the bounds past which a value is "absurd" and the message is
rejected on decode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from rdv.comms.impairment import ImpairmentConfig, ImpairmentUpdate

__all__ = [
    "MAX_ABS_COMMAND",
    "MAX_ABS_POSITION_M",
    "MAX_ABS_VELOCITY_MPS",
    "MAX_AUX",
    "MAX_DIM",
    "MAX_IDS",
    "MAX_TIME_S",
    "MESSAGE_TYPES",
    "TOOL_ID",
    "WORLD_ID",
    "AgentStatus",
    "Beacon",
    "Clock",
    "Command",
    "Links",
    "Message",
    "Metrics",
    "Netem",
    "Odometry",
    "VehicleStatus",
]

WORLD_ID = -1          # src of messages from the world process
TOOL_ID = -2           # src of messages from operator tools (rdv netem)

MAX_DIM = 3                    # spatial dimension M of every vector
MAX_ABS_POSITION_M = 1.0e7     # ~ Earth radius
MAX_ABS_VELOCITY_MPS = 1.0e4
MAX_ABS_COMMAND = 1.0e6        # any command component (kind-specific units)
MAX_AUX = 16                   # kind-specific extra odometry values
MAX_TIME_S = 1.0e9             # sim time, and any duration
MAX_IDS = 100_000              # id lists (status tables, metrics)


@dataclass(frozen=True)
class Beacon:
    """An agent's state broadcast (``agent/<id>/beacon``), at its beacon rate.

    position (M,) m and velocity (M,) m/s from its body's odometry; heading (rad) when
    the body has one. ``wall_ns`` is the sender's wall clock at publish time, used only
    to measure latency.
    """

    TYPE: ClassVar[str] = "beacon"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    kind: str
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    heading: float | None
    wall_ns: int


@dataclass(frozen=True)
class Command:
    """An agent's command to its body (``agent/<id>/cmd``).

    ``u`` is kind-specific (single integrator: the velocity Uc (M,), m/s); the world's
    body registry documents each layout. ``t`` is the sim time of the odometry the
    command was computed from; ``next_t`` the sim time of the agent's next command (the
    world waits for it in lockstep).
    """

    TYPE: ClassVar[str] = "cmd"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    kind: str
    u: tuple[float, ...]
    next_t: float


@dataclass(frozen=True)
class Odometry:
    """A body's state as its agent's sensor sees it (``agent/<id>/odom``), from the world.

    ``aux`` holds kind-specific extra values (documented by the body registry).
    """

    TYPE: ClassVar[str] = "odom"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    body: int
    kind: str
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    heading: float | None
    aux: tuple[float, ...]


@dataclass(frozen=True)
class Links:
    """The neighbours an agent used for its guidance, in priority order, and Uc (M,)."""

    TYPE: ClassVar[str] = "links"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    neighbours: tuple[int, ...]
    guidance: tuple[float, ...]


@dataclass(frozen=True)
class AgentStatus:
    """An agent's counters (``agent/<id>/status``), a few times per sim second.

    sent:           beacons it published.
    received:       well-formed beacons from others that reached its receive path.
    dropped_loss:   ... of those lost to independent or bursty loss (impairment).
    dropped_range:  ... of those not heard because the sender was out of range.
    rejected:       payloads on beacon keys that failed validation (malformed, unknown
                    version, NaN/inf, absurd values, spoofed sender).
    outdated:       delivered beacons older than the one already held for that sender.
    expired:        table entries dropped for staleness (sim time).
    missed_beacons: beacons from others that never reached its receive path (gaps in each
                    sender's sequence numbers): lost by the network, by Zenoh under
                    congestion, or from a full receive ring (one that arrives out of
                    order is counted here too, when its gap opens).
    missed_odometry: odometry of its body that never reached its control step (gaps in
                    the body's odometry sequence numbers): lost on the way, undecodable,
                    or replaced by a newer one before its process got to it. Each may be
                    a skipped control period.
                    Both are lower bounds (see agent.core.sequence_gap): what a sender
                    sent before its first message heard, after its last or while it was
                    gone is not seen.
    table:          ids in its neighbour table; neighbours: ids it used, priority order.
    latency_*_ms:   publish → table latency (wall clock), over the last status period.
    impairment:     the impairment in effect; netem_nonce the last ``rdv netem`` applied.
    final:          True for the last status, sent on shutdown.
    """

    TYPE: ClassVar[str] = "status"
    VERSION: ClassVar[int] = 3
    src: int
    seq: int
    t: float
    kind: str
    sent: int
    received: int
    dropped_loss: int
    dropped_range: int
    rejected: int
    outdated: int
    expired: int
    missed_beacons: int
    missed_odometry: int
    table: tuple[int, ...]
    neighbours: tuple[int, ...]
    latency_p50_ms: float | None
    latency_p99_ms: float | None
    impairment: ImpairmentConfig
    netem_nonce: int
    final: bool

    @property
    def dropped(self) -> int:
        return self.dropped_loss + self.dropped_range


@dataclass(frozen=True)
class Clock:
    """The world's sim clock (``clock``): t = tick · dt.

    speed: the requested speed (0: lockstep, as fast as the participants allow);
    rate: measured sim seconds per wall second since the previous clock message.
    """

    TYPE: ClassVar[str] = "clock"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    tick: int
    dt: float
    speed: float
    rate: float
    wall_ns: int


@dataclass(frozen=True)
class Metrics:
    """Ground-truth swarm metrics from rdv/math/metrics.py (``metrics``).

    ids (N,), positions (N, M) m and travelled (N,) m (path length since the body
    appeared) of the alive bodies; diameter and d_xm (eq. 22, with ``eps``) in metres.
    """

    TYPE: ClassVar[str] = "metrics"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    alive: int
    ids: tuple[int, ...]
    positions: tuple[tuple[float, ...], ...]
    travelled: tuple[float, ...]
    diameter: float
    dxm: float
    eps: float


@dataclass(frozen=True)
class Netem:
    """A run-time impairment change (``netem``) for one agent (``target``) or all (None).

    ``reset`` first returns the target(s) to the scenario's impairment; then ``update``
    applies. ``nonce`` identifies the change; agents echo it in their status.
    """

    TYPE: ClassVar[str] = "netem"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    nonce: int
    target: int | None
    reset: bool
    update: ImpairmentUpdate


@dataclass(frozen=True)
class VehicleStatus:
    """How a fixed-wing agent flies its MAVLink vehicle (``agent/<id>/vehicle``), 1 Hz of
    the vehicle's time; ``t`` is that time.

    interface:        the autopilot interface it flies ("reposition", "attitude").
    mode:             the vehicle's mode name, from its HEARTBEAT, lower case ("guided").
    commands_sent:    flying commands sent (repositions, or attitude set-points).
    command_rate_hz:  ... per second of vehicle time in GUIDED, since the start.
    expected_rate_hz: the rate it asks of itself.
    refused:          flying commands the vehicle answered with a result other than
                      ACCEPTED.
    failsafe_entries: times the vehicle's HEARTBEAT turned to MAV_STATE_CRITICAL.
    silences:         times the vehicle fell silent for 3 s of wall time.
    final:            True for the last one, sent on shutdown.
    """

    TYPE: ClassVar[str] = "vehicle"
    VERSION: ClassVar[int] = 1
    src: int
    seq: int
    t: float
    interface: str
    mode: str
    commands_sent: int
    command_rate_hz: float
    expected_rate_hz: float
    refused: int
    failsafe_entries: int
    silences: int
    final: bool


Message = (Beacon | Command | Odometry | Links | AgentStatus | Clock | Metrics | Netem
           | VehicleStatus)
MESSAGE_TYPES: tuple[type, ...] = (Beacon, Command, Odometry, Links, AgentStatus, Clock,
                                   Metrics, Netem, VehicleStatus)
