"""What the monitor draws, with no I/O: the swarm as an observer sees it, and frames of it.

Pure (numpy only: no Zenoh, no Rerun). :mod:`rdv.monitor.node` feeds a :class:`SwarmState`
the validated messages it hears on the bus; every frame period it takes a :class:`Frame`
(arrays, one row per agent) that :mod:`rdv.monitor.rerun_log` turns into Rerun entities.
The same :class:`Frame` shape is built from a whole-swarm simulation for ``--rrd``.

Frames: x east, y north, z up (metres). Agents whose position has M ≤ 2 components are
*ground* agents, drawn on the 2-D map (M = 1 is padded with y = 0); M = 3 agents are
drawn in the 3-D view with an attitude. Attitude is a body frame x forward, y left, z up,
rotated by R = Rz(ψ) · Ry(−γ) · Rx(−η): heading ψ (counter-clockwise from x, as in the
point-mass aircraft's eq. 57), flight-path angle γ (nose up positive) and bank η with the
sign of eq. 58 (η > 0 turns ψ counter-clockwise, so the aircraft leans into its turn).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rdv.comms.impairment import ImpairmentConfig
from rdv.comms.messages import AgentStatus, Beacon, Command, Links

__all__ = [
    "KIND_COLORS",
    "AgentView",
    "Frame",
    "LossWindow",
    "SwarmState",
    "Trails",
    "attitude_quaternions",
    "command_vector",
    "decimate",
    "edge_rows",
    "impairment_ranges",
    "isolated_count",
    "kind_color",
    "pad_positions",
    "pitch_from_velocity",
    "status_events",
]

# Colours by kind (sRGB 0-255); unknown kinds get a stable colour from their name.
KIND_COLORS: dict[str, tuple[int, int, int]] = {
    "single_integrator": (66, 135, 245),
    "double_integrator": (245, 154, 35),
    "car": (46, 184, 92),
    "pointmass_aircraft": (230, 57, 70),
    "fixed_wing": (168, 85, 247),
}
_PALETTE = ((23, 190, 207), (188, 189, 34), (227, 119, 194), (140, 86, 75), (127, 127, 127))


def kind_color(kind: str) -> tuple[int, int, int]:
    """The colour of ``kind`` (stable across processes and runs)."""
    c = KIND_COLORS.get(kind)
    if c is not None:
        return c
    return _PALETTE[zlib.crc32(kind.encode()) % len(_PALETTE)]


def pad_positions(positions: np.ndarray, dim: int) -> np.ndarray:
    """(N, M) → (N, dim): pad missing axes with 0 (a 1-D swarm on the x axis)."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"positions must be (N, M), got shape {p.shape}")
    if p.shape[1] >= dim:
        return p[:, :dim]
    return np.hstack([p, np.zeros((p.shape[0], dim - p.shape[1]))])


def pitch_from_velocity(velocity: np.ndarray) -> np.ndarray:
    """Flight-path angle γ (N,) rad of 3-D velocities (N, 3): atan2(v_z, |v_xy|)."""
    v = np.asarray(velocity, dtype=np.float64).reshape(-1, 3)
    return np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))


def attitude_quaternions(heading_rad: np.ndarray, pitch_rad: np.ndarray,
                         bank_rad: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4), xyzw, of R = Rz(ψ) · Ry(−γ) · Rx(−η) (see the module doc)."""
    psi = np.asarray(heading_rad, dtype=np.float64)
    gam = np.asarray(pitch_rad, dtype=np.float64)
    eta = np.asarray(bank_rad, dtype=np.float64)
    hz, hy, hx = psi / 2.0, -gam / 2.0, -eta / 2.0
    cz, sz, cy, sy, cx, sx = np.cos(hz), np.sin(hz), np.cos(hy), np.sin(hy), np.cos(hx), \
        np.sin(hx)
    # q = qz ⊗ qy ⊗ qx (intrinsic z-y'-x'').
    w = cz * cy * cx + sz * sy * sx
    x = cz * cy * sx - sz * sy * cx
    y = cz * sy * cx + sz * cy * sx
    z = sz * cy * cx - cz * sy * sx
    return np.stack([x, y, z, w], axis=-1)


def command_vector(kind: str, u: Sequence[float], dim: int, heading_rad: float | None,
                   velocity: Sequence[float]) -> np.ndarray | None:
    """The command as an arrow in space (dim,), or None when it is not one.

    single_integrator: u is the commanded velocity (m/s). double_integrator: u is the
    commanded acceleration (m/s²). car: u = (ω_h, φ); drawn along the steered front wheel,
    heading θ + φ, as long as the current speed (m/s). Other kinds (the aircraft's
    (F_T, F_N, η)) have no spatial command vector: None.
    """
    if kind in ("single_integrator", "double_integrator"):
        if len(u) != dim:
            return None
        return np.asarray(u, dtype=np.float64)
    if kind == "car" and len(u) == 2 and heading_rad is not None and dim >= 2:
        speed = math.hypot(*velocity[:2]) if len(velocity) >= 2 else 0.0
        a = heading_rad + float(u[1])
        out = np.zeros(dim)
        out[0], out[1] = speed * math.cos(a), speed * math.sin(a)
        return out
    return None


def edge_rows(ids: Sequence[int], neighbours: Sequence[Sequence[int]]) -> np.ndarray:
    """Directed edges (E, 2) as row indices (i uses j), for neighbours that have a row.

    ``ids`` (N,) are the agents of the frame, ``neighbours[r]`` the ids agent ``ids[r]``
    used. Neighbours absent from the frame (not heard by the monitor) are left out.
    """
    row = {int(i): r for r, i in enumerate(ids)}
    out = [(r, row[j]) for r, nb in enumerate(neighbours) for j in nb if j in row and
           row[j] != r]
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def decimate(n: int, max_count: int) -> np.ndarray:
    """At most ``max_count`` indices of range(n), evenly spread, first and last kept."""
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    if max_count >= n:
        return np.arange(n, dtype=np.int64)
    if max_count <= 1:
        return np.array([n - 1], dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n - 1, max_count)).astype(np.int64))


class LossWindow:
    """Beacon loss over windows of time, from each agent's cumulative counters (its
    status's ``received`` and ``dropped``: the beacons that reached its receive path, and
    those of them its impairment dropped, loss or range).

    :meth:`agent` takes one agent's counters and returns the fraction dropped since its
    previous reading (None when nothing arrived meanwhile); :meth:`swarm` the fraction
    over every agent's readings since the previous call. A counter that went back (the
    agent restarted) starts that agent's window again from zero.
    """

    def __init__(self) -> None:
        self._last: dict[int, tuple[int, int]] = {}
        self._received = 0
        self._dropped = 0

    def agent(self, agent_id: int, received: int, dropped: int) -> float | None:
        r0, d0 = self._last.get(agent_id, (0, 0))
        if received < r0 or dropped < d0:
            r0 = d0 = 0
        self._last[agent_id] = (received, dropped)
        dr, dd = received - r0, dropped - d0
        self._received += dr
        self._dropped += dd
        return dd / dr if dr > 0 else None

    def swarm(self) -> float | None:
        r, d = self._received, self._dropped
        self._received = self._dropped = 0
        return d / r if r > 0 else None


def isolated_count(statuses: Iterable[AgentStatus]) -> int:
    """How many of these agents have an empty neighbour table (hear no one)."""
    return sum(1 for s in statuses if not s.table)


def impairment_ranges(configs: Iterable[ImpairmentConfig]) -> dict[str, tuple[float, float]]:
    """(min, max) over agents of each impairment setting in effect.

    Keys: ``loss`` (expected loss fraction, independent and Gilbert–Elliott together),
    ``delay_s``, ``jitter_s`` and ``range_m`` (left out when every agent is unlimited).
    """
    cs = list(configs)
    if not cs:
        return {}
    out = {}
    for name, values in (("loss", [c.mean_loss for c in cs]), ("delay_s", [c.delay_s for c in cs]),
                         ("jitter_s", [c.jitter_s for c in cs])):
        out[name] = (float(min(values)), float(max(values)))
    finite = [c.range_m for c in cs if math.isfinite(c.range_m)]
    if finite:
        out["range_m"] = (float(min(finite)), float(max(finite)))
    return out


def status_events(prev: AgentStatus | None, cur: AgentStatus,
                  ever_heard: bool = True) -> list[tuple[str, str]]:
    """Warnings and notes (level, text) from one agent's status compared with its last.

    Levels are Rerun's: "INFO", "WARN". Counters only grow within one agent's run; a
    counter that shrank means the agent restarted. Isolation is reported when the table
    empties (not at start-up, before the agent has heard anyone), and its end only if
    the agent had heard someone before (``ever_heard``).
    """
    out: list[tuple[str, str]] = []
    if prev is not None and (cur.sent < prev.sent or cur.received < prev.received):
        out.append(("WARN", "counters went back: the agent restarted"))
        prev = None
    expired = cur.expired - (prev.expired if prev else 0)
    if expired > 0:
        out.append(("WARN", f"{expired} stale neighbour(s) dropped from the table "
                            f"(now {len(cur.table)} in it)"))
    rejected = cur.rejected - (prev.rejected if prev else 0)
    if rejected > 0:
        out.append(("WARN", f"{rejected} beacon payload(s) rejected (malformed, spoofed "
                            "or absurd)"))
    missed = cur.missed_odometry - (prev.missed_odometry if prev else 0)
    if missed > 0:
        out.append(("WARN", f"{missed} odometry message(s) missed (lost on the way or "
                            "replaced before use): control periods may have been skipped"))
    if not cur.table and prev is not None and prev.table:
        out.append(("WARN", "neighbour table empty: no guidance (isolated)"))
    if prev is not None and not prev.table and cur.table and ever_heard:
        out.append(("INFO", f"hears neighbours again ({len(cur.table)} in the table)"))
    if prev is not None and cur.impairment != prev.impairment:
        out.append(("INFO", f"impairment now {cur.impairment.describe()}"))
    if cur.final:
        out.append(("INFO", f"stopped: sent {cur.sent}, received {cur.received}, dropped "
                            f"{cur.dropped} beacons"))
    return out


@dataclass
class AgentView:
    """What the monitor knows of one agent (its latest messages)."""

    agent_id: int
    alive: bool = False
    ever_alive: bool = False            # its liveliness token was seen at least once
    kind: str | None = None
    beacon: Beacon | None = None
    beacon_fresh: bool = False          # a beacon arrived since the last frame
    links: Links | None = None
    command: Command | None = None
    status: AgentStatus | None = None
    eps_m: float | None = None          # from the scenario, when the monitor has one
    silent: bool = False                # the failsafe warning is raised
    ever_heard: bool = False            # its neighbour table was non-empty at least once


@dataclass(frozen=True)
class Frame:
    """The swarm at sim time ``t`` s, one row per agent with a known position.

    ids (N,), kinds (N,), dims (N,) the agents' own M, positions (N, 3) m (padded),
    velocities (N, 3) m/s, headings (N,) rad (NaN: none), eps (N,) m, guidance (N, 3)
    (NaN rows: unknown), command (N, 3) (NaN rows: none, see :func:`command_vector`),
    bank (N,) rad (0 when unknown), edges (E, 2) row pairs (i uses j), fresh (N,) bool
    (a beacon since the previous frame), beacon_wall_ns (N,) publish wall clock.
    """

    t: float
    ids: np.ndarray
    kinds: tuple[str, ...]
    dims: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    headings: np.ndarray
    eps: np.ndarray
    guidance: np.ndarray
    command: np.ndarray
    bank: np.ndarray
    edges: np.ndarray
    fresh: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    beacon_wall_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.ids.size)

    @property
    def ground(self) -> np.ndarray:
        """Row mask of the agents on the 2-D map (M ≤ 2)."""
        return self.dims <= 2

    @property
    def air(self) -> np.ndarray:
        """Row mask of the agents in the 3-D view (M = 3)."""
        return self.dims == 3

    def pitch(self) -> np.ndarray:
        return pitch_from_velocity(self.velocities)

    def quaternions(self) -> np.ndarray:
        h = np.where(np.isfinite(self.headings), self.headings,
                     np.arctan2(self.velocities[:, 1], self.velocities[:, 0]))
        return attitude_quaternions(h, self.pitch(), self.bank)


class SwarmState:
    """The swarm as heard on the bus. Feed it validated messages; take frames.

    ``default_eps_m`` is used for agents whose ε is not known (the world's metrics ε,
    which is the scenario's when every agent shares one).
    """

    def __init__(self, default_eps_m: float = 1.0,
                 eps_by_id: Mapping[int, float] | None = None) -> None:
        self.agents: dict[int, AgentView] = {}
        self.default_eps_m = default_eps_m
        self.eps_by_id = dict(eps_by_id or {})
        self.t = 0.0                      # latest sim time heard (clock, or any message)

    def agent(self, agent_id: int) -> AgentView:
        a = self.agents.get(agent_id)
        if a is None:
            a = self.agents[agent_id] = AgentView(agent_id, eps_m=self.eps_by_id.get(agent_id))
        return a

    def _time(self, t: float) -> None:
        if t > self.t:
            self.t = t

    def on_beacon(self, b: Beacon) -> None:
        a = self.agent(b.src)
        if a.beacon is None or (b.t, b.seq) >= (a.beacon.t, a.beacon.seq):
            a.beacon = b
            a.kind = b.kind
            a.beacon_fresh = True
        self._time(b.t)

    def on_links(self, m: Links) -> None:
        a = self.agent(m.src)
        if a.links is None or (m.t, m.seq) >= (a.links.t, a.links.seq):
            a.links = m
        self._time(m.t)

    def on_command(self, c: Command) -> bool:
        """Take a command; True if the agent had been silent (its failsafe cleared)."""
        a = self.agent(c.src)
        if a.command is None or (c.t, c.seq) >= (a.command.t, a.command.seq):
            a.command = c
            a.kind = c.kind
        self._time(c.t)
        if a.silent:
            a.silent = False
            return True
        return False

    def on_status(self, s: AgentStatus) -> list[tuple[str, str]]:
        """Take a status; return its events (see :func:`status_events`)."""
        a = self.agent(s.src)
        held = a.status
        if held is not None and (s.t, s.seq) < (held.t, held.seq) and not s.final:
            return []
        a.status = s
        a.kind = s.kind
        self._time(s.t)
        events = status_events(held, s, ever_heard=a.ever_heard)
        a.ever_heard = a.ever_heard or bool(s.table)
        return events

    def on_alive(self, agent_id: int, alive: bool) -> None:
        a = self.agent(agent_id)
        a.alive = alive
        a.ever_alive = a.ever_alive or alive
        if not alive:
            a.silent = False

    def on_clock(self, t: float) -> None:
        self._time(t)

    def alive_count(self) -> int:
        return sum(1 for a in self.agents.values() if a.alive)

    def newly_silent(self, timeout_s: float) -> list[tuple[int, float]]:
        """Alive agents whose latest command is older than ``timeout_s`` at sim time t.

        Returns (id, age s) for each agent that just became silent (the world then
        steps its body with the kind's failsafe command). Each is reported once until
        it commands again (:meth:`on_command` returns True then).
        """
        out = []
        for a in self.agents.values():
            if not a.alive or a.silent or a.command is None:
                continue
            age = self.t - a.command.next_t
            if age > timeout_s:
                a.silent = True
                out.append((a.agent_id, self.t - a.command.t))
        return out

    def frame(self, t: float | None = None) -> Frame:
        """The swarm now: every agent heard (a beacon) and not gone.

        Gone: its liveliness token went away, or it sent its final status. Marks every
        beacon as seen (``fresh`` is relative to the previous frame).
        """
        rows = [a for a in sorted(self.agents.values(), key=lambda v: v.agent_id)
                if a.beacon is not None and (a.alive or not a.ever_alive)
                and not (a.status is not None and a.status.final)]
        n = len(rows)
        pos = np.zeros((n, 3))
        vel = np.zeros((n, 3))
        head = np.full(n, np.nan)
        eps = np.zeros(n)
        guid = np.full((n, 3), np.nan)
        cmd = np.full((n, 3), np.nan)
        bank = np.zeros(n)
        dims = np.zeros(n, dtype=np.int64)
        fresh = np.zeros(n, dtype=bool)
        wall = np.zeros(n, dtype=np.int64)
        kinds = []
        nbrs: list[tuple[int, ...]] = []
        for r, a in enumerate(rows):
            b = a.beacon
            assert b is not None
            m = len(b.position)
            dims[r] = m
            pos[r, :m] = b.position
            vel[r, :m] = b.velocity
            if b.heading is not None:
                head[r] = b.heading
            eps[r] = a.eps_m if a.eps_m is not None else self.default_eps_m
            kind = a.kind or b.kind
            kinds.append(kind)
            if a.links is not None and len(a.links.guidance) == m:
                guid[r] = 0.0
                guid[r, :m] = a.links.guidance
            nbrs.append(a.links.neighbours if a.links is not None else ())
            if a.command is not None:
                c = command_vector(kind, a.command.u, m, b.heading, b.velocity)
                if c is not None:
                    cmd[r] = 0.0
                    cmd[r, :m] = c
                if kind == "pointmass_aircraft" and len(a.command.u) == 3:
                    bank[r] = a.command.u[2]
            fresh[r] = a.beacon_fresh
            wall[r] = b.wall_ns
            a.beacon_fresh = False
        ids = np.asarray([a.agent_id for a in rows], dtype=np.int64)
        return Frame(t=self.t if t is None else t, ids=ids, kinds=tuple(kinds), dims=dims,
                     positions=pos, velocities=vel, headings=head, eps=eps, guidance=guid,
                     command=cmd, bank=bank, edges=edge_rows(ids, nbrs), fresh=fresh,
                     beacon_wall_ns=wall)


class Trails:
    """Where each agent has been: at most ``max_points`` positions per agent, one per
    ``every_s`` sim seconds (the newest position is always the trail's last point).

    ``update(frame)`` takes a frame; ``strips(ids)`` gives one (K, 3) array per id.
    """

    def __init__(self, every_s: float = 0.5, max_points: int = 200) -> None:
        if every_s < 0.0 or max_points < 2:
            raise ValueError("every_s must be >= 0 and max_points >= 2")
        self.every_s = every_s
        self.max_points = max_points
        self._points: dict[int, list[np.ndarray]] = {}
        self._last_t: dict[int, float] = {}
        self._head: dict[int, np.ndarray] = {}

    def update(self, frame: Frame) -> None:
        for r, i in enumerate(frame.ids.tolist()):
            p = frame.positions[r].copy()
            pts = self._points.setdefault(i, [])
            last = self._last_t.get(i)
            if last is None or frame.t - last >= self.every_s - 1e-12:
                pts.append(p)
                self._last_t[i] = frame.t
                if len(pts) > self.max_points:
                    del pts[0]
                self._head.pop(i, None)
            else:
                self._head[i] = p

    def strip(self, agent_id: int) -> np.ndarray:
        """(K, 3) positions of ``agent_id``, oldest first (K = 0 when never seen)."""
        pts = list(self._points.get(agent_id, []))
        head = self._head.get(agent_id)
        if head is not None:
            pts.append(head)
        return np.asarray(pts, dtype=np.float64).reshape(-1, 3)

    def strips(self, ids: Iterable[int]) -> list[np.ndarray]:
        return [self.strip(int(i)) for i in ids]
