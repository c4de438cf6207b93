"""The agent process: one Zenoh session carrying one or more independent agents.

``run(config)`` opens the session, subscribes, declares one liveliness token per agent
(after its subscriptions, so whoever sees the token can already reach it), then loops:

* beacons stay in a ring buffer inside Zenoh (:meth:`rdv.comms.session.Bus.subscribe_newest`)
  until the main thread drains them, every ``rx_period_s`` of wall time and whenever
  anything else wakes it, so it always drains them before acting on an odometry;
* the other subscriptions (odometry, the world clock, liveliness, netem) go through the
  process's typed inbox (:class:`rdv.comms.inbox.Inbox`), drained on the main thread in
  batches; the newest *valid* odometry per local agent is kept, and once the beacons are
  drained it makes that agent act (see :mod:`rdv.agent.core`).

Why beacons are pulled: they are the only traffic that grows with the swarm (N − 1 per
beacon period per agent), and agents act at staggered phases, so pushed beacons arrived
one by one, each waking the process for a cold-cache pass through the receive path. A
drain every ``rx_period_s`` handles them in batches; they reach the neighbour table at
most ``rx_period_s`` late (counted in the measured latency), and an agent acts at its
control rate, usually 10 Hz, so that delay is a tenth of a period at the default 10 ms.
If the process stalls for longer than the ring holds, the oldest beacons are dropped,
which for state broadcasts is the right loss: their senders' newer beacons follow. Each
agent counts them, with any other loss on the way, as gaps in the senders' sequence
numbers (``missed_beacons`` in its status).

:class:`AgentReceiver` is that receive side (beacons, world clock, netem, liveliness),
shared with the fixed-wing agent (:mod:`rdv.agent.fixed_wing`). Each payload is decoded
once per process and offered to every local agent's own receive path; co-located agents
still hear each other only through Zenoh. A bad payload never raises: it is counted by
reason and source key by every agent it was for (in their statuses) and logged once per
key; so is a message whose ``src`` is not its key's owner. Nor does anything an agent
publishes: each local agent sends through its own :class:`rdv.comms.outbox.Outbox`, so a
message that cannot go on the wire (a guidance beyond the codec's limits, from a hostile
neighbour's beacon far out) is counted, dropped and logged once per type.

SIGINT/SIGTERM (or the death of the parent launcher, when ``parent_pid`` is set) stop
the loop; each agent then publishes a final status and the session closes.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rdv.agent.core import Actions, AgentCore
from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.inbox import Inbox
from rdv.comms.messages import Beacon, Clock, Netem, Odometry, Voices
from rdv.comms.outbox import Outbox
from rdv.comms.receive import receive
from rdv.comms.session import CONTROL, Bus, Pull, SessionOptions
from rdv.scenario import AgentParams

__all__ = ["AgentProcessConfig", "AgentReceiver", "run"]

log = logging.getLogger("rdv.agent")

_BATCH = 4096
RX_PERIOD_S = 0.01          # wall s between beacon drains (the latency it may add)
FINAL_LINGER_S = 0.1        # wall s the final statuses get to leave before the session closes
BEACON_RING = 8192          # beacons held for the next drain (~0.8 s of 1000 agents at 10 Hz)


@dataclass(frozen=True)
class AgentProcessConfig:
    """One agent process: the swarm, its agents (one or more), and how to join Zenoh."""

    swarm: str
    agents: tuple[AgentParams, ...]
    session: SessionOptions = field(default_factory=SessionOptions)
    parent_pid: int | None = None
    rx_period_s: float = RX_PERIOD_S

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rx_period_s) and 0.0 < self.rx_period_s <= 1.0):
            raise ConfigError("--rx-period", f"must be in (0, 1] s, got {self.rx_period_s!r}")
        try:
            keys.check_swarm(self.swarm)
        except ValueError as err:
            raise ConfigError("--swarm", str(err)) from None
        if not self.agents:
            raise ConfigError("--ids", "no agents to run")
        ids = [a.agent_id for a in self.agents]
        if len(set(ids)) != len(ids):
            raise ConfigError("--ids", "an agent id is given twice")


class _Agent:
    """One local agent: its core and its publishers."""

    def __init__(self, bus: Bus, swarm: str, params: AgentParams) -> None:
        self.core = AgentCore(params)
        i = params.agent_id
        self.pub_beacon = bus.publisher(keys.beacon(swarm, i))
        self.pub_cmd = bus.publisher(keys.cmd(swarm, i), CONTROL)
        self.pub_links = bus.publisher(keys.links(swarm, i))
        self.pub_status = bus.publisher(keys.status(swarm, i))
        self.outbox = Outbox(self.core.faults.append)    # the process logs the faults

    def publish(self, out: Actions) -> None:
        # Beacon first: it is put before the command that releases the world in lockstep
        # (the command, at CONTROL priority, can still leave ahead of it).
        for pub, msg in ((self.pub_beacon, out.beacon), (self.pub_links, out.links),
                         (self.pub_status, out.status), (self.pub_cmd, out.command)):
            if msg is not None:
                self.outbox.send(pub, msg)


class AgentReceiver:
    """The receive side of an agent process, for its local agents' cores: beacons (pulled
    from a ring inside Zenoh), the world clock, netem changes, liveliness and (for an
    agent process) the odometry, through the process's inbox. Every refusal is counted
    by each core it was for and logged once per source key by the inbox's
    :class:`~rdv.comms.receive.Rejections`. The newest valid odometry of each core
    waits in :attr:`pending` until the process acts on it."""

    def __init__(self, cores: list[AgentCore], inbox: Inbox) -> None:
        self.cores = cores
        self.inbox = inbox
        self.pending: dict[int, Odometry] = {}
        self.beacons: Pull | None = None
        self._faults_logged = [0] * len(cores)

    def subscribe(self, bus: Bus, swarm: str, odometry: bool = True) -> None:
        """Subscribe to the swarm's keys (and each core's odometry, with ``odometry``)."""
        inbox = self.inbox
        self.beacons = bus.subscribe_newest(keys.beacons_all(swarm), BEACON_RING)
        bus.subscribe(keys.clock(swarm), inbox.messages(Clock, self.on_clock, self.reject))
        bus.subscribe(keys.netem_all(swarm), inbox.messages(Netem, self.on_netem, self.reject))
        bus.subscribe(keys.router_voices(swarm), inbox.messages(Voices, self.on_voices,
                                                                self.reject))
        bus.subscribe_liveliness(keys.alive_all(swarm), inbox.raw(self.on_alive))
        if odometry:
            for core in self.cores:
                bus.subscribe(keys.odom(swarm, core.id), inbox.messages(
                    Odometry, self.odometry_handler(core), self.rejecter(core)))

    def reject(self, key: str, reason: str, detail: str = "") -> None:
        """A message for every local agent was refused."""
        self.inbox.rejections(key, reason, detail)
        for c in self.cores:
            c.reject(key, reason, detail)

    def rejecter(self, core: AgentCore) -> Callable[[str, str, str], None]:
        """The refusal counter of a message for ``core`` alone (its odometry)."""
        def reject(key: str, reason: str, detail: str = "") -> None:
            self.inbox.rejections(key, reason, detail)
            core.reject(key, reason, detail)
        return reject

    def odometry_handler(self, core: AgentCore) -> Callable[[str, Odometry], None]:
        """The handler of ``core``'s odometry: it keeps the newest valid one in
        :attr:`pending` (never the newest payload: a bad one is refused first)."""
        def on_odometry(key: str, odom: Odometry) -> None:
            held = self.pending.get(core.id)
            if core.admit_odometry(odom, key) and (held is None or odom.t >= held.t):
                self.pending[core.id] = odom
        return on_odometry

    def drain_beacons(self) -> None:
        """Offer every beacon buffered since the last drain to every local agent."""
        if self.beacons is not None:
            for key, payload in self.beacons.drain():
                self.on_beacon(key, payload)

    def on_beacon(self, key: str, payload: bytes) -> None:
        b = receive(key, payload, Beacon, self.reject)
        if b is not None:
            wall = time.time_ns()
            for c in self.cores:
                c.receive_beacon(b, wall, key)

    def on_clock(self, key: str, c: Clock) -> None:
        for core in self.cores:
            core.on_clock(c, key)

    def on_netem(self, key: str, msg: Netem) -> None:
        for core in self.cores:
            core.apply_netem(msg)

    def on_voices(self, key: str, v: Voices) -> None:
        for core in self.cores:
            core.on_voices(v)

    def on_alive(self, key: str, alive: bool) -> None:
        if not alive:
            j = keys.agent_id_from_key(key)
            if j is not None:
                for c in self.cores:
                    c.peer_departed(j)

    def log_faults(self) -> None:
        """Log each core's new fault descriptions (once each), and its notices."""
        for k, c in enumerate(self.cores):
            if len(c.faults) > self._faults_logged[k]:
                for f in c.faults[self._faults_logged[k]:]:
                    log.error("agent %d: %s", c.id, f)
                self._faults_logged[k] = len(c.faults)
            for notice in c.notices:
                log.info("agent %d: %s", c.id, notice)
            c.notices.clear()


def run(config: AgentProcessConfig) -> int:
    """Run the agents until stopped. Returns the process exit status (0)."""
    swarm = config.swarm
    inbox = Inbox(config.parent_pid, logger=log)
    bus = Bus(config.session)
    try:
        agents = {p.agent_id: _Agent(bus, swarm, p) for p in config.agents}
        local = list(agents.values())
        rx = AgentReceiver([a.core for a in local], inbox)
        rx.subscribe(bus, swarm)
        for i in agents:
            bus.declare_token(keys.alive(swarm, i))
        ids = sorted(agents)
        log.info("agents %s up in swarm %r (%s, zid %s)", _ids_text(ids), swarm,
                 config.session.mode, bus.zid())
        while not inbox.stopped:
            inbox.drain(timeout_s=config.rx_period_s, max_items=_BATCH)
            rx.drain_beacons()
            # Only the newest odometry per local agent: a process that lags acts on the
            # present, not on a backlog of stale fixes.
            for i, odom in rx.pending.items():
                a = agents[i]
                a.publish(a.core.on_odometry(odom, key=keys.odom(swarm, i)))
            rx.pending.clear()
            rx.log_faults()
        log.info("agents %s stopping (%s)", _ids_text(ids), inbox.stop_reason)
        for a in local:
            a.outbox.send(a.pub_status, a.core.status(final=True))
            if a.outbox.total_unsent:
                log.warning("agent %d: %d message(s) could not be published: %s", a.core.id,
                            a.outbox.total_unsent, dict(a.outbox.unsent))
        rx.log_faults()
        return 0
    finally:
        bus.close(linger_s=FINAL_LINGER_S if inbox.stopped else 0.0)


def _ids_text(ids: list[int]) -> str:
    if len(ids) <= 4:
        return ",".join(map(str, ids))
    return f"{ids[0]}..{ids[-1]} ({len(ids)})"
