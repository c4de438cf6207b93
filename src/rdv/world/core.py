"""The world's state and rules, with no I/O: bodies by kind, commands, failsafe, steps.

The world process (:mod:`rdv.world.node`) owns one :class:`WorldCore` and does the messaging
and the waiting; everything here is deterministic given the calls.

Time is an integer tick: t = tick · dt. Per tick the process (1) publishes odometry for
the bodies :meth:`odometry_due` names, (2) in lockstep waits until :meth:`waiting_for`
is empty, (3) calls :meth:`step`.

Bodies with a size (the scenario's radii): after every step the world finds the bodies
closer than the sum of their radii. A pair coming into contact starts an *episode*
(:meth:`WorldCore.take_contact_events` hands each one out once, for the process to log);
the smallest gap and the episodes are part of :meth:`WorldCore.swarm_metrics`.

A body's command is the latest its agent sent; if that is older than
``command_timeout_s`` of sim time (or there is none), the body gets its kind's failsafe
(zero) command. Lockstep bookkeeping per body: ``next_due`` is the tick of its agent's
next command (from the command's ``next_t``); a body is "waited for" at tick k when
next_due ≤ k and its latest command is older than tick k, unless it missed a lockstep
deadline and has not commanded since ("late").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rdv.comms.clock import due_tick
from rdv.comms.config import ConfigError, field_float, field_int
from rdv.comms.messages import Command
from rdv.kinds import KINDS, Body, InitialPose, Kind, OdomRows
from rdv.math import metrics
from rdv.scenario import Scenario

__all__ = ["BODIES", "BodyInit", "ContactEvent", "WorldCore", "WorldParams", "world_params"]

# The kinds whose bodies the world integrates (the others fly MAVLink vehicles).
BODIES: dict[str, Kind] = {name: kind for name, kind in KINDS.items() if kind.body is not None}


@dataclass(frozen=True)
class BodyInit:
    """A body the scenario defines: its agent id, kind, pose, join time (sim s) and
    radius (m; 0: a point)."""

    agent_id: int
    kind: str
    pose: InitialPose
    join_at_s: float = 0.0
    radius_m: float = 0.0


@dataclass(frozen=True)
class ContactEvent:
    """Two bodies came into contact at sim time t: ids i < j, their gap (m, < 0)."""

    t: float
    i: int
    j: int
    gap_m: float


@dataclass(frozen=True)
class WorldParams:
    """The world's rules. Times in sim seconds unless marked wall; rates per sim second.

    start_quorum        the clock holds at 0 until this many bodies are present (None:
                        every body with join_at_s == 0), or no body has joined for
                        start_timeout_wall_s (wall s; each join restarts the wait).
    lockstep_deadline_wall_s  in lockstep, how long to wait for one command before
                        stepping without it.
    bodiless_ids        scenario agents that have no body here (aircraft flown over
                        MAVLink): their joining is expected, not an error.
    """

    dim: int
    bodies: tuple[BodyInit, ...]
    dt_s: float = 0.01
    speed: float = 1.0
    odom_rate_hz: float = 10.0
    clock_rate_hz: float = 10.0
    metrics_rate_hz: float = 4.0
    command_timeout_s: float = 0.5
    lockstep_deadline_wall_s: float = 2.0
    start_quorum: int | None = None
    start_timeout_wall_s: float = 60.0
    metrics_eps_m: float = 1.0
    body_params: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    max_time_s: float | None = None
    bodiless_ids: frozenset[int] = frozenset()

    def __post_init__(self) -> None:
        field_int(self.dim, "dim", min_value=1, max_value=3)
        field_float(self.dt_s, "dt", min_value=0.0, min_exclusive=True, max_value=10.0)
        field_float(self.speed, "speed", min_value=0.0, max_value=1e6)
        for name in ("odom_rate_hz", "clock_rate_hz", "metrics_rate_hz"):
            field_float(getattr(self, name), name.removesuffix("_hz"), min_value=0.0,
                        min_exclusive=True)
        field_float(self.command_timeout_s, "command_timeout", min_value=0.0,
                    min_exclusive=True)
        field_float(self.lockstep_deadline_wall_s, "lockstep_deadline", min_value=0.0,
                    min_exclusive=True)
        field_float(self.start_timeout_wall_s, "start_timeout", min_value=0.0)
        field_float(self.metrics_eps_m, "metrics_eps", min_value=0.0)
        if self.max_time_s is not None:
            field_float(self.max_time_s, "max_time", min_value=0.0)
        seen = set()
        for b in self.bodies:
            if b.kind not in BODIES:
                raise ConfigError(f"agents[{b.agent_id}].kind", f"no body kind {b.kind!r}; "
                                  f"this world has {', '.join(sorted(BODIES))}")
            if len(b.pose.position) != self.dim:
                raise ConfigError(f"agents[{b.agent_id}].position",
                                  f"has {len(b.pose.position)} coordinates, dim is {self.dim}")
            if b.agent_id in seen:
                raise ConfigError("agents", f"agent id {b.agent_id} appears twice")
            seen.add(b.agent_id)
        if self.start_quorum is not None:
            field_int(self.start_quorum, "start_quorum", min_value=0)
        for kind, mapping in self.body_params:
            if kind not in BODIES:
                raise ConfigError(f"world.bodies.{kind}", "no such body kind")
            try:
                BODIES[kind].body.params(dict(mapping))
            except ConfigError as err:
                raise ConfigError(f"world.bodies.{kind}.{err.field}",
                                  str(err).split(": ", 1)[-1]) from None

    def every(self, rate_hz: float) -> int:
        """Ticks between two events at ``rate_hz`` (at least 1)."""
        return max(1, round(1.0 / (rate_hz * self.dt_s)))


def world_params(scn: Scenario, *, speed: float | None = None,
                 max_time_s: float | None = None) -> WorldParams:
    """The world's rules for a scenario: its bodies (not the agents that fly MAVLink
    vehicles) and its [world] settings; ``speed`` overrides the scenario's."""
    w = scn.world
    return WorldParams(
        dim=scn.dim,
        bodies=tuple(BodyInit(a.agent_id, a.params.kind, a.pose, a.join_at_s, a.radius_m)
                     for a in scn.agents if a.params.kind in BODIES),
        dt_s=w.dt_s, speed=w.speed if speed is None else speed,
        odom_rate_hz=w.odom_rate_hz, clock_rate_hz=w.clock_rate_hz,
        metrics_rate_hz=w.metrics_rate_hz, command_timeout_s=w.command_timeout_s,
        lockstep_deadline_wall_s=w.lockstep_deadline_wall_s,
        start_timeout_wall_s=w.start_timeout_wall_s, metrics_eps_m=scn.metrics_eps_m,
        body_params=w.body_params, max_time_s=max_time_s, bodiless_ids=scn.vehicle_ids)


@dataclass
class _Group:
    """All present bodies of one kind, as rows."""

    kind: Kind
    params: Any
    ids: list[int] = field(default_factory=list)
    states: np.ndarray | None = None
    commands: np.ndarray | None = None
    cmd_t: np.ndarray | None = None        # sim time of the latest command (−inf: none)
    next_due: np.ndarray | None = None     # tick of the agent's next command
    last_odom: np.ndarray | None = None    # tick of the latest odometry sent
    late: np.ndarray | None = None
    travelled: np.ndarray | None = None

    @property
    def body(self) -> Body:
        assert self.kind.body is not None
        return self.kind.body

    def row(self, agent_id: int) -> int:
        return self.ids.index(agent_id)


class WorldCore:
    """Bodies, commands and the step, for one world."""

    def __init__(self, p: WorldParams) -> None:
        self.p = p
        self.tick = 0
        self.by_id = {b.agent_id: b for b in p.bodies}
        params = {k: dict(v) for k, v in p.body_params}
        self.groups: dict[str, _Group] = {
            name: _Group(kind, kind.body.params(params.get(name, {})))
            for name, kind in BODIES.items()}
        self.kind_of: dict[int, str] = {}
        self.ever_present: set[int] = set()
        self.given_up: set[int] = set()      # scheduled joins we stopped waiting for
        self.odom_every = p.every(p.odom_rate_hz)
        self.clock_every = p.every(p.clock_rate_hz)
        self.metrics_every = p.every(p.metrics_rate_hz)
        q = p.start_quorum
        self.start_quorum = sum(1 for b in p.bodies if b.join_at_s <= 0.0) if q is None else q
        self.started = self.start_quorum == 0
        self.sized = any(b.radius_m > 0.0 for b in p.bodies)
        self.touching: set[tuple[int, int]] = set()
        self.contact_count = 0
        self.gap_m: float | None = None           # the smallest gap now
        self.min_gap_m: float | None = None       # ... and since the start
        self._events: list[ContactEvent] = []     # not yet taken by the process
        self._unreported: list[tuple[int, int]] = []   # not yet in a metrics message

    # ------------------------------------------------------------------ time
    @property
    def t(self) -> float:
        return self.tick * self.p.dt_s

    # ------------------------------------------------------------------ bodies
    def present(self) -> list[int]:
        return sorted(self.kind_of)

    def add_body(self, agent_id: int) -> str | None:
        """Create the body of agent ``agent_id`` at its scenario pose. Returns an error
        string if the scenario has no such agent (the caller logs it once)."""
        init = self.by_id.get(agent_id)
        if init is None:
            return f"agent {agent_id} is not in the scenario: it gets no body"
        if agent_id in self.kind_of:
            return None
        g = self.groups[init.kind]
        m = self.p.dim
        state = g.body.init(init.pose, m, g.params)[None, :]
        cmd = g.body.failsafe(state, g.params)
        row = dict(states=state, commands=cmd, cmd_t=np.array([-math.inf]),
                   next_due=np.array([self.tick]), last_odom=np.array([-1]),
                   late=np.array([False]), travelled=np.zeros(1))
        if g.states is None or not g.ids:
            for name, value in row.items():
                setattr(g, name, value)
        else:
            for name, value in row.items():
                setattr(g, name, np.concatenate([getattr(g, name), value]))
        g.ids.append(agent_id)
        self.kind_of[agent_id] = init.kind
        self.ever_present.add(agent_id)
        if not self.started and len(self.kind_of) >= self.start_quorum:
            self.started = True
        return None

    def remove_body(self, agent_id: int) -> bool:
        kind = self.kind_of.pop(agent_id, None)
        if kind is None:
            return False
        g = self.groups[kind]
        r = g.row(agent_id)
        g.ids.pop(r)
        for name in ("states", "commands", "cmd_t", "next_due", "last_odom", "late",
                     "travelled"):
            setattr(g, name, np.delete(getattr(g, name), r, axis=0))
        return True

    def start_anyway(self) -> None:
        self.started = True

    # ------------------------------------------------------------------ commands
    def set_command(self, cmd: Command) -> tuple[str, str] | None:
        """Store a validated command. Returns (reason, description) if it is refused:
        ``body`` (its agent has no body), ``kind``, ``field`` (wrong width), or ``future``:
        stamped after the world's own time (an agent answers odometry the world sent, so
        no genuine command is; one step of slack), which would otherwise make every later
        genuine command look old and pin the body."""
        kind = self.kind_of.get(cmd.src)
        if kind is None:
            return "body", f"command from agent {cmd.src}, which has no body"
        if cmd.kind != kind:
            return "kind", f"command of kind {cmd.kind!r} for a {kind} body"
        g = self.groups[kind]
        width = g.kind.command_size(self.p.dim)
        if len(cmd.u) != width:
            return "field", f"command has {len(cmd.u)} values, a {kind} takes {width}"
        if cmd.t > self.t + self.p.dt_s + 1e-9:
            return "future", f"command stamped t = {cmd.t:g} s at t = {self.t:g} s"
        r = g.row(cmd.src)
        if cmd.t < g.cmd_t[r]:
            return None                                  # an older one, reordered
        g.commands[r] = cmd.u
        g.cmd_t[r] = cmd.t
        g.next_due[r] = due_tick(cmd.next_t, self.p.dt_s)
        g.late[r] = False
        return None

    # ------------------------------------------------------------------ lockstep
    def odometry_due(self) -> list[tuple[str, list[int]]]:
        """(kind, rows) of bodies to publish odometry for at this tick: whenever an agent
        is due and has not had odometry since, and otherwise once the body's latest is an
        odometry period old. So an agent that acts at the odometry rate or faster gets
        odometry only when it acts, at its own phase (not a second, useless one per
        period), and a silent agent's body still gets it at the odometry rate. A body gets
        at most one per tick (calling again after a join only adds the new body)."""
        out = []
        k = self.tick
        for kind, g in self.groups.items():
            if not g.ids:
                continue
            due = (g.next_due <= k) & (g.last_odom < g.next_due)
            aged = k - g.last_odom >= self.odom_every
            rows = np.flatnonzero((g.last_odom < k) & (due | aged)).tolist()
            if rows:
                out.append((kind, rows))
        return out

    def mark_odometry_sent(self, kind: str, rows: list[int]) -> None:
        self.groups[kind].last_odom[rows] = self.tick

    def waiting_for(self) -> list[int]:
        """Agents whose command for this tick the world still needs (lockstep)."""
        k = self.tick
        t_min = self.t - 0.5 * self.p.dt_s
        out = []
        for g in self.groups.values():
            if not g.ids:
                continue
            rows = np.flatnonzero((g.next_due <= k) & (g.cmd_t < t_min) & ~g.late)
            out.extend(g.ids[r] for r in rows)
        return sorted(out)

    def joins_pending(self) -> list[int]:
        """Scenario agents due to have joined by now that never appeared (lockstep waits
        for them, so a late join happens at its scenario time)."""
        t = self.t + 1e-9
        return sorted(b.agent_id for b in self.p.bodies
                      if b.join_at_s <= t and b.agent_id not in self.ever_present
                      and b.agent_id not in self.given_up)

    def mark_late(self, agent_ids: list[int]) -> None:
        for i in agent_ids:
            kind = self.kind_of.get(i)
            if kind is not None:
                g = self.groups[kind]
                g.late[g.row(i)] = True

    def give_up_joins(self, agent_ids: list[int]) -> None:
        self.given_up.update(agent_ids)

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance every body by one tick with its command (or its failsafe)."""
        dt = self.p.dt_s
        t = self.t
        for g in self.groups.values():
            if not g.ids:
                continue
            fresh = (t - g.cmd_t) <= self.p.command_timeout_s + 1e-9
            u = g.commands
            if not fresh.all():
                u = np.where(fresh[:, None], u, g.body.failsafe(g.states, g.params))
            before = g.body.odometry(g.states, g.params).positions
            g.states = g.body.step(g.states, u, dt, g.params)
            after = g.body.odometry(g.states, g.params).positions
            g.travelled = g.travelled + np.sqrt(((after - before) ** 2).sum(axis=1))
        self.tick += 1
        if self.sized:
            self._check_contacts()

    def _check_contacts(self) -> None:
        ids, P, _ = self.snapshot()
        if len(ids) < 2:
            self.touching = set()
            return
        c = metrics.contacts(P, np.array([self.by_id[i].radius_m for i in ids]))
        self.gap_m = c.min_gap_m
        self.min_gap_m = c.min_gap_m if self.min_gap_m is None else min(self.min_gap_m,
                                                                         c.min_gap_m)
        now = {(ids[a], ids[b]): gap for (a, b), gap in zip(c.pairs, c.gaps, strict=True)}
        for pair in sorted(set(now) - self.touching):
            self.contact_count += 1
            self._events.append(ContactEvent(self.t, pair[0], pair[1], now[pair]))
            self._unreported.append(pair)
        self.touching = set(now)

    def take_contact_events(self) -> list[ContactEvent]:
        """The contact episodes that began since the last call, each handed out once."""
        out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------ observation
    def odometry(self, kind: str) -> OdomRows:
        g = self.groups[kind]
        return g.body.odometry(g.states, g.params)

    def ids(self, kind: str) -> list[int]:
        return self.groups[kind].ids

    def snapshot(self) -> tuple[list[int], np.ndarray, np.ndarray]:
        """(ids ascending, positions (N, M), travelled (N,)) of every present body."""
        ids: list[int] = []
        pos, trav = [], []
        for g in self.groups.values():
            if g.ids:
                ids.extend(g.ids)
                pos.append(g.body.odometry(g.states, g.params).positions)
                trav.append(g.travelled)
        if not ids:
            return [], np.zeros((0, self.p.dim)), np.zeros(0)
        P, D = np.concatenate(pos), np.concatenate(trav)
        order = np.argsort(ids)
        return [ids[i] for i in order], P[order], D[order]

    def swarm_metrics(self) -> Mapping[str, Any]:
        """Ids, positions, travelled, diameter and d_xm of the present bodies; with sizes
        the gaps, the contact count and the episodes begun since the previous call."""
        ids, P, D = self.snapshot()
        n = len(ids)
        new, self._unreported = self._unreported, []
        return {"ids": ids, "positions": P, "travelled": D,
                "diameter": metrics.diameter(P) if n else 0.0,
                "dxm": metrics.dxm(P, self.p.metrics_eps_m) if n else 0.0,
                "gap": _finite(self.gap_m), "min_gap": _finite(self.min_gap_m),
                "contacts": self.contact_count,
                "new_contacts": tuple(i for pair in new for i in pair)}


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)
