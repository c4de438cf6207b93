"""The world process: owns the bodies, integrates them, publishes odometry, clock, metrics.

``run(config)`` loops over ticks (t = tick · dt):

1. drain the inbox (liveliness: bodies appear and vanish with their agents; commands;
   netem changes, which it remembers and replays to agents that join later);
2. publish the clock (at its rate, before the odometry of the same tick, so that agents
   have the world's time to check the odometry against) and the odometry
   :meth:`WorldCore.odometry_due` names;
3. **speed K > 0**: wait for the tick's wall-clock deadline (K sim s per wall s);
   **speed 0 (lockstep)**: wait until every body due at this tick has its command for
   this tick, and every scenario join due by now has appeared, each with a wall-clock
   deadline (then it steps without them and logs it once);
4. publish the metrics at their rate; step (and log each contact episode between
   bodies with a size, once).

Before the first step the clock holds at 0 until the start quorum of bodies is present.
Refused messages (undecodable, not from their key's owner, a command stamped ahead of the
world's time, for a body it does not have, ...) are counted by reason and source key,
logged once per key, never raised, and published in every Metrics message (``rejected``)
for ``rdv up`` and ``rdv status`` to show.

Nothing it publishes can raise either: every message goes through one
:class:`rdv.comms.outbox.Outbox`, which counts and drops what cannot be sent (``unsent``
in the metrics). A body whose command the speed bound cut, and a body that left the world
(:mod:`rdv.world.core`), are each logged once, as a warning.
"""

from __future__ import annotations

import collections
import logging
import os
import time
from dataclasses import dataclass, field

from rdv.comms import keys
from rdv.comms.clock import Pacer
from rdv.comms.config import ConfigError
from rdv.comms.impairment import ImpairmentUpdate
from rdv.comms.inbox import Inbox
from rdv.comms.messages import WORLD_ID, Clock, Command, Metrics, Netem, Odometry
from rdv.comms.outbox import Outbox
from rdv.comms.session import CONTROL, Bus, SessionOptions
from rdv.world.core import WorldCore, WorldParams

__all__ = ["NetemMemory", "WorldConfig", "run"]

log = logging.getLogger("rdv.world")

_REPUBLISH_WALL_S = 0.2


@dataclass(frozen=True)
class WorldConfig:
    swarm: str
    params: WorldParams
    session: SessionOptions = field(default_factory=SessionOptions)
    parent_pid: int | None = None

    def __post_init__(self) -> None:
        try:
            keys.check_swarm(self.swarm)
        except ValueError as err:
            raise ConfigError("--swarm", str(err)) from None


class NetemMemory:
    """The run-time impairment changes so far, to replay to agents that join later.

    Mirrors the agents' rule: a change with ``reset`` returns its target(s) to the
    scenario's impairment, then applies its update; changes compose in order.
    """

    def __init__(self) -> None:
        self.all = ImpairmentUpdate()                    # since the last global reset
        self.chains: dict[int, ImpairmentUpdate] = {}    # agents with targeted changes
        self.recorded = False

    def record(self, msg: Netem) -> None:
        self.recorded = True
        if msg.target is None:
            if msg.reset:
                self.all = msg.update
                self.chains.clear()
            else:
                self.all = self.all.then(msg.update)
                self.chains = {i: c.then(msg.update) for i, c in self.chains.items()}
        elif msg.reset:
            self.chains[msg.target] = msg.update
        else:
            self.chains[msg.target] = self.chains.get(msg.target, self.all).then(msg.update)

    def replay_for(self, agent_id: int) -> tuple[bool, ImpairmentUpdate] | None:
        """(reset, update) that brings a newly joined agent to the current setting."""
        if not self.recorded:
            return None
        return True, self.chains.get(agent_id, self.all)


class _World:
    def __init__(self, config: WorldConfig, bus: Bus, inbox: Inbox) -> None:
        self.config = config
        self.p = config.params
        self.core = WorldCore(self.p)
        self.bus = bus
        self.inbox = inbox
        swarm = config.swarm
        self.swarm = swarm
        self.odom_pubs: dict[int, object] = {}
        self.odom_seq: dict[int, int] = {}
        self.odom_sent: dict[int, tuple[int, bytes]] = {}   # body -> (tick, its odometry)
        self.pub_clock = bus.publisher(keys.clock(swarm), CONTROL)
        self.pub_metrics = bus.publisher(keys.metrics(swarm))
        self.pub_netem = bus.publisher(keys.netem_replay(swarm), CONTROL)
        self.seq = {"clock": 0, "metrics": 0, "netem": 0}
        self.netem = NetemMemory()
        self.rejections = inbox.rejections
        self.outbox = Outbox(lambda text: log.error("t=%.2f s: %s", self.core.t, text))
        self.once: set[str] = set()
        self.clock_samples: collections.deque[tuple[float, float]] = collections.deque()

    # ------------------------------------------------------------------ inbox
    @property
    def stop_reason(self) -> str | None:
        return self.inbox.stop_reason

    def drain(self, timeout: float | None = None) -> None:
        """Handle queued messages; block up to ``timeout`` wall seconds for the first."""
        self.inbox.drain(timeout_s=timeout or 0.0)

    def subscribe(self) -> None:
        bus, inbox, swarm = self.bus, self.inbox, self.swarm
        bus.subscribe(keys.cmds_all(swarm), inbox.messages(Command, self.on_command))
        bus.subscribe(keys.netem(swarm), inbox.messages(Netem, self.on_netem))
        bus.subscribe_liveliness(keys.alive_all(swarm), inbox.raw(self.on_alive))

    def on_command(self, key: str, cmd: Command) -> None:
        refused = self.core.set_command(cmd)
        if refused is not None:
            self.rejections(key, *refused)

    def on_netem(self, key: str, msg: Netem) -> None:
        self.netem.record(msg)

    def on_alive(self, key: str, alive: bool) -> None:
        agent_id = keys.agent_id_from_key(key)
        if agent_id is None:
            return
        if alive:
            self.on_join(agent_id)
        elif self.core.remove_body(agent_id):
            self.odom_sent.pop(agent_id, None)   # a body back at this tick is new
            log.info("t=%.2f s: agent %d left; body removed (%d present)", self.core.t,
                     agent_id, len(self.core.kind_of))

    def on_join(self, agent_id: int) -> None:
        if agent_id in self.p.bodiless_ids:     # an aircraft: it flies its own vehicle
            return
        err = self.core.add_body(agent_id)
        if err:
            self.log_once(f"join:{agent_id}", err)
            return
        if agent_id not in self.odom_pubs:
            self.odom_pubs[agent_id] = self.bus.publisher(keys.odom(self.swarm, agent_id), CONTROL)
            self.odom_seq[agent_id] = 0
        log.info("t=%.2f s: agent %d joined; body at %s (%d present)", self.core.t, agent_id,
                 list(self.core.by_id[agent_id].pose.position), len(self.core.kind_of))
        replay = self.netem.replay_for(agent_id)
        if replay is not None:
            reset, update = replay
            self.outbox.send(self.pub_netem, Netem(
                src=WORLD_ID, seq=self._next("netem"), t=self.core.t,
                nonce=int.from_bytes(os.urandom(7), "big"), target=agent_id, reset=reset,
                update=update))

    def log_once(self, key: str, text: str) -> None:
        if key not in self.once:
            self.once.add(key)
            log.warning("%s (logged once)", text)

    # ------------------------------------------------------------------ publishing
    def publish_odometry(self, resend_to: set[int] | None = None) -> None:
        """The odometry due at this tick (:meth:`WorldCore.odometry_due`), or with
        ``resend_to`` this tick's odometry of those bodies again. A body that already had
        this tick's gets the same message, sequence number included: agents count gaps in
        the sequence as missed odometry, and a re-send is not one."""
        core = self.core
        t = core.t
        due = core.odometry_due() if resend_to is None else self._rows_of(resend_to)
        for kind, rows in due:
            odo = core.odometry(kind)
            ids = core.ids(kind)
            for r in rows:
                i = ids[r]
                pub = self.odom_pubs.get(i)
                if pub is None:
                    continue
                sent = self.odom_sent.get(i)
                if sent is not None and sent[0] == core.tick:
                    self.outbox.put(pub, sent[1], Odometry.TYPE)
                    continue
                heading = None if odo.headings is None else float(odo.headings[r])
                payload = self.outbox.send(pub, Odometry(
                    src=WORLD_ID, seq=self.odom_seq[i], t=t, body=i, kind=kind,
                    position=tuple(odo.positions[r].tolist()),
                    velocity=tuple(odo.velocities[r].tolist()), heading=heading,
                    aux=tuple(odo.aux[r].tolist())))
                if payload is not None:
                    self.odom_seq[i] += 1
                    self.odom_sent[i] = (core.tick, payload)
            core.mark_odometry_sent(kind, rows)

    def _rows_of(self, agent_ids: set[int]) -> list[tuple[str, list[int]]]:
        out = []
        for kind, g in self.core.groups.items():
            rows = [r for r, i in enumerate(g.ids) if i in agent_ids]
            if rows:
                out.append((kind, rows))
        return out

    def publish_clock(self) -> None:
        now = time.monotonic()
        t = self.core.t
        # Measured speed over the last ~1 s of wall time (sim s per wall s).
        samples = self.clock_samples
        samples.append((now, t))
        while len(samples) > 2 and now - samples[1][0] >= 1.0:
            samples.popleft()
        w0, t0 = samples[0]
        rate = max(0.0, (t - t0) / (now - w0)) if now - w0 > 1e-3 else 0.0
        self.outbox.send(self.pub_clock, Clock(
            src=WORLD_ID, seq=self._next("clock"), t=t, tick=self.core.tick, dt=self.p.dt_s,
            speed=self.p.speed, rate=min(rate, 1e9), wall_ns=time.time_ns()))

    def publish_metrics(self) -> None:
        mt = self.core.swarm_metrics()
        self.outbox.send(self.pub_metrics, Metrics(
            src=WORLD_ID, seq=self._next("metrics"), t=self.core.t, alive=len(mt["ids"]),
            ids=tuple(mt["ids"]), positions=tuple(map(tuple, mt["positions"].tolist())),
            travelled=tuple(mt["travelled"].tolist()), diameter=float(mt["diameter"]),
            dxm=float(mt["dxm"]), eps=self.p.metrics_eps_m,
            rejected=self.rejections.counts(), gap=mt["gap"], min_gap=mt["min_gap"],
            contacts=mt["contacts"], new_contacts=mt["new_contacts"], failed=mt["failed"],
            bounded=mt["bounded"], unsent=self.outbox.total_unsent))

    def log_bounds(self) -> None:
        """Say, once each, which bodies the speed bound cut and which failed."""
        core, v = self.core, self.p.max_body_speed_mps
        for i in core.take_bounded():
            log.warning("t=%.2f s: body %d was commanded faster than the world's speed bound "
                        "(%g m/s): held to it (logged once per body)", core.t, i, v)
        for f in core.take_failures():
            self.odom_sent.pop(f.agent_id, None)
            log.warning("t=%.2f s: body %d failed: %s; removed, the others carry on", f.t,
                        f.agent_id, f.reason)

    def _next(self, stream: str) -> int:
        n = self.seq[stream]
        self.seq[stream] = n + 1
        return n

    # ------------------------------------------------------------------ waiting
    def wait_start(self) -> None:
        """Hold the clock at 0 until the start quorum is present, or until no agent has
        joined for ``start_timeout_wall_s`` (each join restarts the wait: on a loaded
        machine agent processes come up one after another, and slowly)."""
        core = self.core
        deadline = time.monotonic() + self.p.start_timeout_wall_s
        joined = len(core.kind_of)
        announced = False
        while not core.started and self.stop_reason is None:
            if not announced:
                log.info("waiting for %d agents to join before starting the clock",
                         core.start_quorum)
                self.publish_clock()
                announced = True
            now = time.monotonic()
            if len(core.kind_of) > joined:
                joined, deadline = len(core.kind_of), now + self.p.start_timeout_wall_s
            if now >= deadline:
                log.warning("start: only %d of %d agents, and none joined for %.0f s; "
                            "starting anyway", len(core.kind_of), core.start_quorum,
                            self.p.start_timeout_wall_s)
                core.start_anyway()
                break
            self.drain(timeout=min(0.5, deadline - now))

    def lockstep_wait(self) -> None:
        core = self.core
        waiting = core.waiting_for()
        joins = core.joins_pending()
        if not waiting and not joins:
            return
        self.publish_clock()      # observers (and `rdv up`, for late joins) see the pause
        start = time.monotonic()
        cmd_deadline = start + self.p.lockstep_deadline_wall_s
        join_deadline = start + self.p.start_timeout_wall_s
        republish = start + _REPUBLISH_WALL_S
        while (waiting or joins) and self.stop_reason is None:
            now = time.monotonic()
            if waiting and now >= cmd_deadline:
                for i in waiting:
                    self.log_once(f"late:{i}", f"t={core.t:.2f} s: agent {i} sent no command "
                                  f"within {self.p.lockstep_deadline_wall_s:g} s (wall); "
                                  "stepping without it until it commands again")
                core.mark_late(waiting)
            if joins and now >= join_deadline:
                log.warning("t=%.2f s: agents %s due to join never appeared; not waiting",
                            core.t, joins)
                core.give_up_joins(joins)
            if now >= republish and waiting:
                # Odometry sent before the agent's subscription reached us is lost: resend
                # it, after the clock it is checked against (which may be lost likewise).
                self.publish_clock()
                self.publish_odometry(resend_to=set(waiting))
                republish = now + _REPUBLISH_WALL_S
            ends = [republish if waiting else join_deadline, join_deadline]
            if waiting:
                ends.append(cmd_deadline)
            self.drain(timeout=max(1e-4, min(ends) - now))
            self.publish_odometry()     # only bodies that joined meanwhile get one
            waiting = core.waiting_for()
            joins = core.joins_pending()

    # ------------------------------------------------------------------ main loop
    def loop(self) -> None:
        core, p = self.core, self.p
        self.drain()
        self.wait_start()
        pacer = Pacer(p.speed, p.dt_s, time.monotonic(), core.tick) if p.speed > 0 else None
        clock_tick = -1
        while self.stop_reason is None:
            self.drain()
            if pacer is not None:
                now = time.monotonic()
                pacer.rebase_if_late(core.tick, now)
                while (rem := pacer.deadline(core.tick) - time.monotonic()) > 0 and \
                        self.stop_reason is None:
                    self.drain(timeout=rem)
            if core.tick % core.clock_every == 0 and core.tick != clock_tick:
                self.publish_clock()
                clock_tick = core.tick
            self.publish_odometry()
            if pacer is None:
                self.lockstep_wait()
                if not core.kind_of and not core.joins_pending():
                    # Lockstep with nobody to wait for: the clock holds (nothing to run).
                    self.drain(timeout=0.5)
                    continue
            if core.tick % core.metrics_every == 0:
                self.publish_metrics()
            if p.max_time_s is not None and core.t >= p.max_time_s - 1e-9:
                self.inbox.stop_reason = f"max time {p.max_time_s:g} s reached"
                break
            core.step()
            self.log_bounds()
            for ev in core.take_contact_events():
                log.warning("t=%.2f s: contact between agents %d and %d (gap %.3f m)", ev.t,
                            ev.i, ev.j, ev.gap_m)
        if pacer is not None and pacer.slips:
            log.info("the clock slipped %d times (fell > %.2f s behind speed %g)", pacer.slips,
                     pacer.max_lag_s, p.speed)


def run(config: WorldConfig) -> int:
    """Run the world until stopped (signal, parent exit, or max_time). Returns 0."""
    inbox = Inbox(config.parent_pid, logger=log)
    bus = Bus(config.session)
    try:
        w = _World(config, bus, inbox)
        w.subscribe()
        swarm = config.swarm
        bus.declare_token(keys.world_alive(swarm))
        p = config.params
        log.info("world up: swarm %r, %d scenario bodies, dt %g s, speed %s, zid %s", swarm,
                 len(p.bodies), p.dt_s, "lockstep" if p.speed == 0 else f"{p.speed:g}x",
                 bus.zid())
        w.loop()
        log.info("world stopping at t=%.2f s (%s)", w.core.t, w.stop_reason)
        w.publish_metrics()
        w.publish_clock()
        return 0
    finally:
        bus.close()
