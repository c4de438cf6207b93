"""The agent process: one Zenoh session carrying one or more independent agents.

``run(config)`` opens the session, subscribes, declares one liveliness token per agent
(after its subscriptions, so whoever sees the token can already reach it), then loops:

* beacons stay in a ring buffer inside Zenoh (:meth:`rdv.comms.session.Bus.subscribe_newest`)
  until the main thread drains them, every ``rx_period_s`` of wall time and whenever
  anything else wakes it, so it always drains them before acting on an odometry;
* the other subscriptions' callbacks (odometry, liveliness, netem) only enqueue
  ``(kind, key, payload)`` on one queue, which the main thread drains in batches:
  beacons, liveliness and netem first, then odometry, which is what makes an agent act
  (see :mod:`rdv.agent.core`).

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

Each beacon payload is decoded once per process and offered to every local agent's own
receive path; co-located agents still hear each other only through Zenoh. A bad payload
never raises: it is counted by every local agent and logged once per source key.

SIGINT/SIGTERM (or the death of the parent launcher, when ``parent_pid`` is set) stop
the loop; each agent then publishes a final status and the session closes.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from dataclasses import dataclass, field

from rdv.agent.core import Actions, AgentCore
from rdv.comms import codec, keys
from rdv.comms.config import ConfigError
from rdv.comms.messages import Beacon, Message, Netem, Odometry
from rdv.comms.proc import SourceLog, install_stop_signals, parent_alive
from rdv.comms.session import CONTROL, Bus, Publisher, SessionOptions
from rdv.scenario import AgentParams

__all__ = ["AgentProcessConfig", "run"]

log = logging.getLogger("rdv.agent")

_ODOM, _ALIVE, _NETEM, _STOP = range(4)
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
        self.faults_logged = 0

    def publish(self, out: Actions) -> None:
        # Beacon first: it is put before the command that releases the world in lockstep
        # (the command, at CONTROL priority, can still leave ahead of it).
        faults = self.core.faults
        for pub, msg in ((self.pub_beacon, out.beacon), (self.pub_links, out.links),
                         (self.pub_status, out.status), (self.pub_cmd, out.command)):
            if msg is not None:
                put_message(pub, msg, faults)


def put_message(pub: Publisher, msg: Message, faults: list[str]) -> bool:
    """Encode and publish ``msg``. One that cannot go on the wire (a value out of the
    codec's range) is skipped, never raised: the first such failure per message type is
    described in ``faults``, which the process logs."""
    try:
        pub.put(codec.encode(msg))
        return True
    except codec.EncodeError as err:
        what = f"cannot publish a {type(msg).TYPE} message"
        if not any(f.startswith(what) for f in faults):
            faults.append(f"{what} (skipped; only the first is logged): {err}")
        return False


def run(config: AgentProcessConfig) -> int:
    """Run the agents until stopped. Returns the process exit status (0)."""
    swarm = config.swarm
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    install_stop_signals(inbox, _STOP)
    bus = Bus(config.session)
    agents: dict[int, _Agent] = {}
    bad_beacon = SourceLog(log, "bad beacon")
    bad_odom = SourceLog(log, "bad odometry")
    bad_netem = SourceLog(log, "bad netem")
    stop_reason = None
    try:
        put = inbox.put
        beacons = bus.subscribe_newest(keys.beacons_all(swarm), BEACON_RING)
        bus.subscribe(keys.netem_all(swarm), lambda k, p: put((_NETEM, k, p)))
        bus.subscribe_liveliness(keys.alive_all(swarm), lambda k, a: put((_ALIVE, k, a)))
        for params in config.agents:
            i = params.agent_id
            agents[i] = _Agent(bus, swarm, params)
            bus.subscribe(keys.odom(swarm, i), lambda k, p, i=i: put((_ODOM, i, p)))
        for i in agents:
            bus.declare_token(keys.alive(swarm, i))
        ids = sorted(agents)
        log.info("agents %s up in swarm %r (%s, zid %s)", _ids_text(ids), swarm,
                 config.session.mode, bus.zid())
        local = list(agents.values())
        cores = [a.core for a in local]
        next_parent_check = time.monotonic() + 1.0
        while stop_reason is None:
            try:
                first = inbox.get(timeout=config.rx_period_s)
            except queue.Empty:
                first = None
            batch = [] if first is None else [first]
            while len(batch) < _BATCH:
                try:
                    batch.append(inbox.get_nowait())
                except queue.Empty:
                    break
            for key, payload in beacons.drain():
                on_beacon(key, payload, cores, bad_beacon)
            # Only the newest odometry per local agent: a process that lags acts on the
            # present, not on a backlog of stale fixes.
            odoms: dict[int, bytes] = {}
            for kind, key, payload in batch:
                if kind == _ODOM:
                    odoms[key] = payload
                elif kind == _ALIVE:
                    if not payload:
                        j = keys.agent_id_from_key(key)
                        if j is not None:
                            for c in cores:
                                c.peer_departed(j)
                elif kind == _NETEM:
                    try:
                        msg = codec.decode(payload, Netem)
                    except codec.DecodeError as err:
                        bad_netem(key, str(err))
                        continue
                    for c in cores:
                        c.apply_netem(msg)
                elif kind == _STOP:
                    stop_reason = key
            for i, payload in odoms.items():
                a = agents[i]
                try:
                    odom = codec.decode(payload, Odometry)
                except codec.DecodeError as err:
                    bad_odom(keys.odom(swarm, i), str(err))
                    continue
                a.publish(a.core.on_odometry(odom))
                if len(a.core.faults) > a.faults_logged:
                    for f in a.core.faults[a.faults_logged:]:
                        log.error("agent %d: %s", i, f)
                    a.faults_logged = len(a.core.faults)
            now = time.monotonic()
            if now >= next_parent_check:
                next_parent_check = now + 1.0
                if not parent_alive(config.parent_pid):
                    stop_reason = "parent exited"
        log.info("agents %s stopping (%s)", _ids_text(ids), stop_reason)
        for a in local:
            put_message(a.pub_status, a.core.status(final=True), a.core.faults)
        return 0
    finally:
        bus.close(linger_s=FINAL_LINGER_S if stop_reason is not None else 0.0)


def on_beacon(key: str, payload: bytes, cores: list[AgentCore], bad: SourceLog) -> None:
    """Decode one beacon payload and offer it to every local agent (counted, logged once
    per source and ignored when malformed or sent under another agent's key)."""
    try:
        b = codec.decode(payload, Beacon)
        key_id = keys.agent_id_from_key(key)
        if key_id != b.src:
            raise codec.DecodeError("field", f"sender id {b.src} does not match the key", "src")
    except codec.DecodeError as err:
        bad(key, str(err))
        for c in cores:
            c.reject()
        return
    wall = time.time_ns()
    for c in cores:
        c.receive_beacon(b, wall)


def _ids_text(ids: list[int]) -> str:
    if len(ids) <= 4:
        return ",".join(map(str, ids))
    return f"{ids[0]}..{ids[-1]} ({len(ids)})"
