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

Physics bounds every body. Before a step, every command goes through its kind's
``govern`` (:class:`rdv.kinds.Body`): the kind's actuator limits (saturation, a car's
steering stop), and the scenario's speed bound ``max_body_speed_mps``, which a kind
without a limit of its own (the paper's single integrator) would otherwise lack. Its
default, the fastest velocity a message can carry, is far above any honest command; a
body whose command it cut is *bounded* (handed out once by :meth:`take_bounded`, and
listed in the metrics). After a step, a body that left the world (a coordinate beyond
``extent_m``, a value that is not finite, faster or farther travelled than a message can
carry) is *failed*: removed, never given a new body, handed out once by
:meth:`take_failures` and listed in the metrics, so no message about the others ever
has to carry it. Nothing of it raises; the others carry on.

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
from rdv.comms.messages import (
    MAX_ABS_COMMAND,
    MAX_ABS_POSITION_M,
    MAX_ABS_VELOCITY_MPS,
    Command,
)
from rdv.kinds import KINDS, Body, InitialPose, Kind, OdomRows
from rdv.math import metrics
from rdv.scenario import Scenario

__all__ = ["BODIES", "BodyFailure", "BodyInit", "ContactEvent", "WorldCore", "WorldParams",
           "world_params"]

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
class BodyFailure:
    """Body ``agent_id`` failed at sim time t: ``reason``, one line (it left the world)."""

    t: float
    agent_id: int
    reason: str


# What a metrics message can carry of a body's path length (m).
_MAX_TRAVELLED_M = MAX_ABS_POSITION_M * 1e3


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
    max_body_speed_mps  no body moves faster than this on its commands (m/s; every kind's
                        ``govern``); at most what a message carries.
    extent_m            a body with a coordinate beyond ±extent_m has left the world and
                        failed (m).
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
    max_body_speed_mps: float = MAX_ABS_VELOCITY_MPS
    extent_m: float = 1.0e6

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
        field_float(self.max_body_speed_mps, "max_body_speed", min_value=0.0,
                    min_exclusive=True, max_value=MAX_ABS_VELOCITY_MPS)
        field_float(self.extent_m, "extent", min_value=0.0, min_exclusive=True,
                    max_value=MAX_ABS_POSITION_M)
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
        body_params=w.body_params, max_time_s=max_time_s, bodiless_ids=scn.vehicle_ids,
        max_body_speed_mps=w.max_body_speed_mps, extent_m=w.extent_m)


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
        self.failed: dict[int, BodyFailure] = {}
        self._failures: list[BodyFailure] = []    # not yet taken by the process
        self.bounded: dict[int, float] = {}       # body -> sim s its command was first cut
        self._bounded_new: list[int] = []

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
        if (failure := self.failed.get(agent_id)) is not None:
            return (f"agent {agent_id}'s body failed at t = {failure.t:.2f} s "
                    f"({failure.reason}): it gets no new body")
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
            if (failure := self.failed.get(cmd.src)) is not None:
                return "failed", f"command for body {cmd.src}, failed at t = {failure.t:.2f} s"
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
        """Advance every body by one tick with its command (or its failsafe), within its
        kind's limits and the speed bound; then fail the bodies that left the world."""
        dt = self.p.dt_s
        t = self.t
        out: list[tuple[int, str]] = []
        for g in self.groups.values():
            if not g.ids:
                continue
            fresh = (t - g.cmd_t) <= self.p.command_timeout_s + 1e-9
            u = g.commands
            if not fresh.all():
                u = np.where(fresh[:, None], u, g.body.failsafe(g.states, g.params))
            u, cut = g.body.govern(g.states, u, dt, g.params, self.p.max_body_speed_mps)
            if cut.any():
                for r in np.flatnonzero(cut & fresh):
                    self._mark_bounded(g.ids[r])
            before = g.body.odometry(g.states, g.params).positions
            g.states = g.body.step(g.states, u, dt, g.params)
            after = g.body.odometry(g.states, g.params)
            g.travelled = g.travelled + np.sqrt(((after.positions - before) ** 2).sum(axis=1))
            if not self._in_world(after, g.travelled):
                out.extend((g.ids[r], why) for r, why in self._out_of_world(after, g.travelled))
        self.tick += 1
        for agent_id, why in out:
            self.remove_body(agent_id)
            failure = BodyFailure(self.t, agent_id, why)
            self.failed[agent_id] = failure
            self._failures.append(failure)
        if self.sized:
            self._check_contacts()

    def _mark_bounded(self, agent_id: int) -> None:
        if agent_id not in self.bounded:
            self.bounded[agent_id] = self.t
            self._bounded_new.append(agent_id)

    def _in_world(self, odo: OdomRows, travelled: np.ndarray) -> bool:
        """Whether every body of a group is inside the world (one reduction per value, and a
        NaN fails each comparison): the fast path of every step."""
        aux = odo.aux
        return bool(np.abs(odo.positions).max() <= self.p.extent_m
                    and np.abs(odo.velocities).max() <= MAX_ABS_VELOCITY_MPS
                    and (aux.size == 0 or np.abs(aux).max() <= MAX_ABS_COMMAND)
                    and travelled.max() <= _MAX_TRAVELLED_M)

    def _out_of_world(self, odo: OdomRows, travelled: np.ndarray) -> list[tuple[int, str]]:
        """(row, why) of the bodies that left the world: a value not finite, a coordinate
        beyond ±extent, or a velocity, aux value or path length no message can carry."""
        ext = self.p.extent_m
        pos, vel, aux = odo.positions, odo.velocities, odo.aux
        bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
                & np.isfinite(aux).all(axis=1) & np.isfinite(travelled))
        bad |= (np.abs(pos) > ext).any(axis=1) | (np.abs(vel) > MAX_ABS_VELOCITY_MPS).any(axis=1)
        bad |= (np.abs(aux) > MAX_ABS_COMMAND).any(axis=1) | (travelled > _MAX_TRAVELLED_M)
        out = []
        for r in np.flatnonzero(bad):
            x, v = pos[r], vel[r]
            if not (np.isfinite(x).all() and np.isfinite(v).all()):
                why = "its state is not finite"
            elif (np.abs(x) > ext).any():
                why = (f"it left the world: |x| = {np.abs(x).max():.4g} m > extent "
                       f"{ext:g} m")
            elif (np.abs(v) > MAX_ABS_VELOCITY_MPS).any():
                why = f"|v| = {np.abs(v).max():.4g} m/s: faster than odometry can carry"
            else:
                why = "its odometry or path length is beyond what a message can carry"
            out.append((int(r), why))
        return out

    def take_failures(self) -> list[BodyFailure]:
        """The bodies that failed since the last call, each handed out once."""
        out, self._failures = self._failures, []
        return out

    def take_bounded(self) -> list[int]:
        """The bodies whose command the speed bound first cut since the last call."""
        out, self._bounded_new = self._bounded_new, []
        return out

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
        the gaps, the contact count and the episodes begun since the previous call; the
        failed and the bounded bodies since the start."""
        ids, P, D = self.snapshot()
        n = len(ids)
        new, self._unreported = self._unreported, []
        return {"ids": ids, "positions": P, "travelled": D,
                "diameter": metrics.diameter(P) if n else 0.0,
                "dxm": metrics.dxm(P, self.p.metrics_eps_m) if n else 0.0,
                "gap": _finite(self.gap_m), "min_gap": _finite(self.min_gap_m),
                "contacts": self.contact_count,
                "new_contacts": tuple(i for pair in new for i in pair),
                "failed": tuple(sorted(self.failed)), "bounded": tuple(sorted(self.bounded))}


def _finite(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)
