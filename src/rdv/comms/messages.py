"""The messages between processes: typed, frozen :class:`msgspec.Struct` types.

Every message carries its schema version (``VERSION``; on the wire the type tag is
``"<TYPE>/<VERSION>"``, e.g. ``"beacon/2"``, checked on decode), the sender id ``src`` (an
agent id ≥ 0, or WORLD_ID / TOOL_ID / ROUTER_ID), a sequence number ``seq`` (per sender
and key, from 0) and the sim time ``t`` in seconds at which it was produced. Vectors are tuples of
floats in SI units (metres, m/s, radians). Encoding lives in :mod:`rdv.comms.codec`;
nothing here does I/O.

The field types carry their limits (``Annotated[..., Meta(...)]``): ranges, lengths,
finite floats, the kind-name pattern. msgspec checks them when a message is *decoded*
(constructing one in code checks nothing); the ``MAX_*`` values are the bounds past which
a value is "absurd" and the message is rejected.
"""

import math
from typing import Annotated, ClassVar

from msgspec import Meta, Struct

from rdv.comms.impairment import ImpairmentConfig, ImpairmentUpdate

__all__ = [
    "KIND_PATTERN",
    "MAX_ABS_COMMAND",
    "MAX_ABS_POSITION_M",
    "MAX_ABS_VELOCITY_MPS",
    "MAX_AUX",
    "MAX_DIM",
    "MAX_IDS",
    "MAX_REJECTION_SOURCES",
    "MAX_TIME_S",
    "MESSAGE_TYPES",
    "ROUTER_ID",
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
    "Rejections",
    "VehicleStatus",
    "Voices",
]

WORLD_ID = -1          # src of messages from the world process
TOOL_ID = -2           # src of messages from operator tools (rdv netem)
ROUTER_ID = -3         # src of messages from the swarm's router (rdv router)

MAX_DIM = 3                    # spatial dimension M of every vector
MAX_ABS_POSITION_M = 1.0e7     # ~ Earth radius
MAX_ABS_VELOCITY_MPS = 1.0e4
MAX_ABS_COMMAND = 1.0e6        # any command component (kind-specific units)
MAX_AUX = 16                   # kind-specific extra odometry values
MAX_TIME_S = 1.0e9             # sim time, and any duration
MAX_IDS = 100_000              # id lists (status tables, metrics)
MAX_REJECTION_SOURCES = 64     # source keys a rejection count names (the rest: "other")
KIND_PATTERN = r"^[a-z][a-z0-9_]{0,31}$"
_MAX_U63 = 2**63 - 1
_MAX_ID = 2**31 - 1


def _reals(abs_max: float) -> object:
    """A finite float in [−abs_max, abs_max] (NaN and ±inf fail the range)."""
    return Annotated[float, Meta(ge=-abs_max, le=abs_max)]


Time = Annotated[float, Meta(ge=0.0, le=MAX_TIME_S)]
Src = Annotated[int, Meta(ge=ROUTER_ID, le=_MAX_ID)]
Seq = Annotated[int, Meta(ge=0, le=_MAX_U63)]
Count = Annotated[int, Meta(ge=0, le=_MAX_U63)]
WallNs = Annotated[int, Meta(ge=0, le=_MAX_U63)]
Nonce = Annotated[int, Meta(ge=0, le=_MAX_U63)]
AgentId = Annotated[int, Meta(ge=0, le=_MAX_ID)]
Ids = Annotated[tuple[AgentId, ...], Meta(max_length=MAX_IDS)]
Kind = Annotated[str, Meta(pattern=KIND_PATTERN)]
Position = Annotated[tuple[_reals(MAX_ABS_POSITION_M), ...], Meta(min_length=1,
                                                                   max_length=MAX_DIM)]
Velocity = Annotated[tuple[_reals(MAX_ABS_VELOCITY_MPS), ...], Meta(min_length=1,
                                                                     max_length=MAX_DIM)]
Heading = Annotated[float, Meta(ge=-2.0 * math.pi, le=2.0 * math.pi)] | None
Distance = Annotated[float, Meta(ge=0.0, le=MAX_ABS_POSITION_M * 10)]
Gap = _reals(MAX_ABS_POSITION_M * 10) | None            # between two bodies; < 0: overlap
Latency = Annotated[float, Meta(ge=0.0, le=1e9)] | None
Reason = Annotated[str, Meta(pattern=r"^[a-z][a-z_]{0,31}$")]
SourceKey = Annotated[str, Meta(max_length=256)]


class _Message(Struct, frozen=True, forbid_unknown_fields=True, tag_field="T"):
    """Common to every message: the wire tag ``T`` is ``"<TYPE>/<VERSION>"``."""

    TYPE: ClassVar[str]
    VERSION: ClassVar[int]


class Rejections(Struct, frozen=True, forbid_unknown_fields=True):
    """What a process refused to act on, as counts: ``by_reason`` (reason, count) pairs,
    and ``by_source`` (key expression, count) pairs for at most MAX_REJECTION_SOURCES
    keys (later ones are counted under ``"other"``). The reasons are the codec's
    (:data:`rdv.comms.codec.DECODE_REASONS`) and the receive paths' own (``src``: not
    the key's owner; ``future``: stamped too far ahead; ``dimension``, ``kind``, ...)."""

    by_reason: Annotated[tuple[tuple[Reason, Count], ...], Meta(max_length=64)] = ()
    by_source: Annotated[tuple[tuple[SourceKey, Count], ...],
                         Meta(max_length=MAX_REJECTION_SOURCES + 1)] = ()

    @property
    def total(self) -> int:
        return sum(n for _, n in self.by_reason)

    def reasons(self) -> dict[str, int]:
        return dict(self.by_reason)

    def sources(self) -> dict[str, int]:
        return dict(self.by_source)


class Beacon(_Message, tag="beacon/2"):
    """An agent's state broadcast (``agent/<id>/beacon``), at its beacon rate.

    position (M,) m and velocity (M,) m/s from its body's odometry; heading (rad) when
    the body has one. ``wall_ns`` is the sender's wall clock at publish time, used only
    to measure latency.
    """

    TYPE: ClassVar[str] = "beacon"
    VERSION: ClassVar[int] = 2
    src: Src
    seq: Seq
    t: Time
    kind: Kind
    position: Position
    velocity: Velocity
    heading: Heading
    wall_ns: WallNs


class Command(_Message, tag="cmd/2"):
    """An agent's command to its body (``agent/<id>/cmd``).

    ``u`` is kind-specific (single integrator: the velocity Uc (M,), m/s); the world's
    body registry documents each layout. ``t`` is the sim time of the odometry the
    command was computed from; ``next_t`` the sim time of the agent's next command (the
    world waits for it in lockstep).
    """

    TYPE: ClassVar[str] = "cmd"
    VERSION: ClassVar[int] = 2
    src: Src
    seq: Seq
    t: Time
    kind: Kind
    u: Annotated[tuple[_reals(MAX_ABS_COMMAND), ...], Meta(min_length=1, max_length=MAX_AUX)]
    next_t: Time


class Odometry(_Message, tag="odom/2"):
    """A body's state as its agent's sensor sees it (``world/odom/<id>``), from the world.

    ``aux`` holds kind-specific extra values (documented by the body registry).
    """

    TYPE: ClassVar[str] = "odom"
    VERSION: ClassVar[int] = 2
    src: Src
    seq: Seq
    t: Time
    body: AgentId
    kind: Kind
    position: Position
    velocity: Velocity
    heading: Heading
    aux: Annotated[tuple[_reals(MAX_ABS_COMMAND), ...], Meta(max_length=MAX_AUX)]


class Links(_Message, tag="links/2"):
    """The neighbours an agent used for its guidance, in priority order, and Uc (M,)."""

    TYPE: ClassVar[str] = "links"
    VERSION: ClassVar[int] = 2
    src: Src
    seq: Seq
    t: Time
    neighbours: Ids
    guidance: Annotated[tuple[_reals(MAX_ABS_VELOCITY_MPS * 1e3), ...],
                        Meta(min_length=1, max_length=MAX_DIM)]


class AgentStatus(_Message, tag="status/5"):
    """An agent's counters (``agent/<id>/status``), a few times per sim second.

    sent:           beacons it published.
    received:       well-formed beacons from others that reached its receive path.
    dropped_loss:   ... of those lost to independent or bursty loss (impairment).
    dropped_range:  ... of those not heard because the sender was out of range.
    rejected:       messages its receive path refused: beacons (malformed, another
                    version, NaN/inf, absurd values, not from the key's owner, stamped
                    too far ahead, of another dimension), and odometry and netem changes
                    refused likewise; ``rejections`` breaks them down by reason and key.
    outdated:       delivered beacons older than the one already held for that sender.
    expired:        table entries dropped for staleness (sim time since they arrived).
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
    stale_s, rate_hz: its neighbour-table stale time and beacon rate (what ``rdv netem``
                    checks a delay against).
    conflicted:     the agents it ignores now as speaking with two voices (the router
                    saw two sessions with one's certificate, or one's beacons came in
                    two interleaved sequences; :mod:`rdv.comms.voices`).
    """

    TYPE: ClassVar[str] = "status"
    VERSION: ClassVar[int] = 5
    src: Src
    seq: Seq
    t: Time
    kind: Kind
    sent: Count
    received: Count
    dropped_loss: Count
    dropped_range: Count
    rejected: Count
    outdated: Count
    expired: Count
    missed_beacons: Count
    missed_odometry: Count
    table: Ids
    neighbours: Ids
    latency_p50_ms: Latency
    latency_p99_ms: Latency
    impairment: ImpairmentConfig
    netem_nonce: Nonce
    final: bool
    rejections: Rejections
    stale_s: Annotated[float, Meta(gt=0.0, le=MAX_TIME_S)]
    rate_hz: Annotated[float, Meta(gt=0.0, le=1e6)]
    conflicted: Ids = ()

    @property
    def dropped(self) -> int:
        return self.dropped_loss + self.dropped_range


class Clock(_Message, tag="clock/2"):
    """The world's sim clock (``world/clock``): t = tick · dt.

    speed: the requested speed (0: lockstep, as fast as the participants allow);
    rate: measured sim seconds per wall second since the previous clock message.
    """

    TYPE: ClassVar[str] = "clock"
    VERSION: ClassVar[int] = 2
    src: Src
    seq: Seq
    t: Time
    tick: Annotated[int, Meta(ge=0, le=2**62)]
    dt: Annotated[float, Meta(ge=1e-9, le=1e3)]
    speed: Annotated[float, Meta(ge=0.0, le=1e6)]
    rate: Annotated[float, Meta(ge=0.0, le=1e9)]
    wall_ns: WallNs


class Metrics(_Message, tag="metrics/4"):
    """Ground-truth swarm metrics from rdv/math/metrics.py (``world/metrics``).

    ids (N,), positions (N, M) m and travelled (N,) m (path length since the body
    appeared) of the alive bodies; diameter and d_xm (eq. 22, with ``eps``) in metres.
    ``rejected``: what the world refused (commands, netem changes), by reason and key.

    Bodies with a size (None / empty / 0 in the paper's point model): ``gap`` the
    smallest gap d_ij − r_i − r_j between two bodies now and ``min_gap`` since the
    start, m (negative: in contact); ``contacts`` the contact episodes since the start
    (one per pair each time it comes into contact); ``new_contacts`` the pairs whose
    episode began since the previous metrics, as ids flattened (i0, j0, i1, j1, ...).

    ``failed``: the bodies that left the world since the start (removed: not in ``ids``);
    ``bounded``: the bodies whose commands the world's speed bound cut, since the start
    (:mod:`rdv.world.core`); ``unsent``: the world's messages it could not publish.
    """

    TYPE: ClassVar[str] = "metrics"
    VERSION: ClassVar[int] = 4
    src: Src
    seq: Seq
    t: Time
    alive: Count
    ids: Ids
    positions: Annotated[tuple[Position, ...], Meta(max_length=MAX_IDS)]
    travelled: Annotated[tuple[_reals(MAX_ABS_POSITION_M * 1e3), ...],
                         Meta(max_length=MAX_IDS)]
    diameter: Distance
    dxm: Distance
    eps: Annotated[float, Meta(ge=0.0, le=1e9)]
    rejected: Rejections
    gap: Gap = None
    min_gap: Gap = None
    contacts: Count = 0
    new_contacts: Ids = ()
    failed: Ids = ()
    bounded: Ids = ()
    unsent: Count = 0

    @property
    def contact_pairs(self) -> tuple[tuple[int, int], ...]:
        """``new_contacts`` as (i, j) pairs."""
        c = self.new_contacts
        return tuple((c[k], c[k + 1]) for k in range(0, len(c) - 1, 2))


class Netem(_Message, tag="netem/2"):
    """A run-time impairment change (``ctl/netem``) for one agent (``target``) or all
    (None); the world replays the changes so far on ``world/netem`` to agents that join.

    ``reset`` first returns the target(s) to the scenario's impairment; then ``update``
    applies. ``nonce`` identifies the change; agents echo it in their status.
    """

    TYPE: ClassVar[str] = "netem"
    VERSION: ClassVar[int] = 2
    src: Src
    seq: Seq
    t: Time
    nonce: Nonce
    target: AgentId | None
    reset: bool
    update: ImpairmentUpdate


class VehicleStatus(_Message, tag="vehicle/3"):
    """How a fixed-wing agent flies its MAVLink vehicle (``agent/<id>/vehicle``), 1 Hz of
    the swarm's time; ``t`` is that time (as its beacons').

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
    vehicle_t:        the vehicle's own clock (its time since boot) at the fix the status
                      was sent at, s; None when unknown. For a vehicle that follows the
                      swarm's clock (``rdv uav-bridge --clock world``) t − vehicle_t is how
                      far it fell behind; for an autopilot with its own clock it is not.
    """

    TYPE: ClassVar[str] = "vehicle"
    VERSION: ClassVar[int] = 3
    src: Src
    seq: Seq
    t: Time
    interface: Kind
    mode: Kind
    commands_sent: Count
    command_rate_hz: Annotated[float, Meta(ge=0.0, le=1e6)]
    expected_rate_hz: Annotated[float, Meta(ge=0.0, le=1e6)]
    refused: Count
    failsafe_entries: Count
    silences: Count
    final: bool
    vehicle_t: Time | None = None


class Voices(_Message, tag="voices/1"):
    """Who speaks with two voices, as the swarm's router sees it (``router/voices``), on
    every change and once per wall second.

    conflicted: the agents of which two or more sessions present the certificate (its
                common name), ascending; sessions: how many, for each.
    ``t`` is the world clock's time as the router last heard it (0 before it has).
    """

    TYPE: ClassVar[str] = "voices"
    VERSION: ClassVar[int] = 1
    src: Src
    seq: Seq
    t: Time
    conflicted: Ids
    sessions: Annotated[tuple[Count, ...], Meta(max_length=MAX_IDS)]


Message = (Beacon | Command | Odometry | Links | AgentStatus | Clock | Metrics | Netem
           | VehicleStatus | Voices)
MESSAGE_TYPES: tuple[type, ...] = (Beacon, Command, Odometry, Links, AgentStatus, Clock,
                                   Metrics, Netem, VehicleStatus, Voices)
