"""One agent's logic, with no I/O: receive path, neighbour table, guidance, command.

The agent process (:mod:`rdv.agent.node`) feeds an :class:`AgentCore` the messages it
receives and publishes what the core returns; several cores can share one process, each
with its own state and table. The core never integrates its own commands: its position
is its body's odometry.

Sim time: the core's clock is the time stamp of its latest odometry. It acts (guidance
and command) on the first odometry at or after its next control time, publishes a
beacon when its beacon period has elapsed, and a status a few times per sim second.
It also follows the world's clock (:meth:`AgentCore.on_clock`), through which no single
time stamp can pin it (:mod:`rdv.comms.receive`): an odometry stamped more than
``future_s`` after the world clock is refused, and so is a beacon stamped that far after
the later of the two clocks; an own clock found ahead of the world's (a forged first
odometry, before the world clock was heard) is given up at the next odometry.

With a separation to keep (the scenario's bodies have a size), the guidance is then
limited so that the agent never closes on any agent in its table faster than the
barrier allows (:mod:`rdv.math.separation`), and the kind applies the same barrier to
its own motion (a car's speed along its heading).

Receive path for a beacon from another agent:
future check → its sender's sequence (gaps counted; a back step is evidence of a second
voice) → dimension check → a conflicted sender stops here → impairment (range, loss,
delay; :mod:`rdv.comms.impairment`) → delay line (sim time) → neighbour table
(:mod:`rdv.agent.neighbours`), which keeps each neighbour until ``stale_s`` after its
latest beacon *arrived* (so a delay is not death). Every refusal is counted by reason
and source key (:class:`rdv.comms.receive.Rejections`), and sent in the status.

**One identity, one voice** (:mod:`rdv.comms.voices`). A sender the router saw with two
sessions (:meth:`AgentCore.on_voices`), or whose beacon sequence went back twice within
the voice window, is *conflicted*: the table forgets it, its beacons (and those waiting
in the delay line) are ignored, so the guidance does not follow it, until one voice
remains; the status names the conflicted senders.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.agent.neighbours import NeighbourTable
from rdv.comms.impairment import DelayLine, LinkImpairment
from rdv.comms.messages import (
    AgentStatus,
    Beacon,
    Clock,
    Command,
    Links,
    Netem,
    Odometry,
    Voices,
)
from rdv.comms.receive import ClockFollower, Rejections
from rdv.comms.voices import VoiceWatch
from rdv.kinds import KINDS, OdomView
from rdv.math.guidance import guidance_and_neighbours
from rdv.math.separation import clearance, keep_separation
from rdv.scenario.agent import AgentParams

__all__ = ["Actions", "AgentCore", "is_back_step", "next_instant", "sequence_gap"]

_T_TOL = 1e-6          # sim-time tolerance when comparing stamps on the world's tick grid
_LATENCY_CAP = 20_000  # latency samples kept per status period
_REORDER_WINDOW = 64   # a message more than this many seq numbers back is not just late
_MAX_GAP = 1 << 16     # a longer jump forward is a resync (a sender's bug), not loss


SeqState = tuple[int, int | None]   # (newest sequence number, restart candidate)


def sequence_gap(state: SeqState | None, seq: int) -> tuple[int, SeqState]:
    """(messages missed, the new state) on receiving ``seq`` from one sender, whose
    state is ``state`` (None before its first message).

    A jump forward by k > 1 is k − 1 missed messages; a jump of more than _MAX_GAP is a
    resync, not loss (no radio loses 65,536 messages in a row; a sender's bug, or a
    forged number, must not wreck the counter). A message at most _REORDER_WINDOW back
    arrived late or twice: it is not counted again (a reordered message was counted as
    missed when the gap opened). One further back may be a restarted sender: it becomes
    the restart candidate, and the sender's sequence restarts there only if its next
    message follows on from it, so one stray message does not reset the sequence.
    The counts are lower bounds: losses before a sender's first message, after its last,
    or while it was gone are not seen.
    """
    if state is None:
        return 0, (seq, None)
    newest, candidate = state
    if seq > newest:
        gap = seq - newest - 1
        return (0 if gap > _MAX_GAP else gap), (seq, None)
    if newest - seq <= _REORDER_WINDOW:
        return 0, state
    if candidate is not None and 0 < seq - candidate <= _REORDER_WINDOW:
        return seq - candidate - 1, (seq, None)      # the restart is confirmed
    return 0, (newest, seq)


def is_back_step(state: SeqState | None, seq: int, new_state: SeqState) -> bool:
    """Whether ``seq`` (which took a sender's sequence from ``state`` to ``new_state``,
    :func:`sequence_gap`) went back: not above the newest number, and not the message
    that confirmed a restart. One session's messages on one key arrive in order, so a
    back step is a second stream on that key (:mod:`rdv.comms.voices`), or the first
    message of a restarted sender."""
    if state is None or seq > state[0]:
        return False
    return not (state[1] is not None and new_state == (seq, None))


def next_instant(now: float, phase: float, period: float, tol_s: float = _T_TOL) -> float:
    """The first instant φ + k·T (k integer) after ``now + tol_s``: an instant within
    ``tol_s`` of ``now`` counts as reached (the tolerance of acting on it), so the next
    one is a whole period on."""
    k = math.floor((now + tol_s - phase) / period)
    return phase + (k + 1) * period


@dataclass
class Actions:
    """What the core wants published after an odometry message (None: nothing)."""

    command: Command | None = None
    beacon: Beacon | None = None
    links: Links | None = None
    status: AgentStatus | None = None


class AgentCore:
    """The state of one agent. All inputs are validated messages (see comms.codec)."""

    def __init__(self, params: AgentParams) -> None:
        self.p = params
        self.id = params.agent_id
        self.spec = KINDS[params.kind]
        self.control_params = self.spec.control_params(dict(params.control))
        self.control_state: Any = None
        self.gains = np.asarray(params.gains, dtype=np.float64)
        self.separation = params.separation
        self.table = NeighbourTable(self.id, params.stale_s)
        self.link = LinkImpairment(self.id, params.impairment)
        self.delay = DelayLine()
        self.base_impairment = params.impairment
        self.netem_nonce = 0
        self.odom: Odometry | None = None
        self.now = 0.0
        self.next_control_t = -math.inf
        self.next_beacon_t = -math.inf
        self.next_status_t = -math.inf
        self.last_command: Command | None = None
        self.last_neighbours: tuple[int, ...] = ()
        self.seq = {"beacon": 0, "cmd": 0, "links": 0, "status": 0}
        self.sent = self.received = self.dropped_loss = self.dropped_range = 0
        self.outdated = self.expired = self.missed_odometry = 0
        self.rejections = Rejections()    # by reason and source key (the process logs)
        self.world_clock = ClockFollower(params.future_s)
        self.missed_beacons = 0
        self.odom_seq: SeqState | None = None          # the world's odometry sequence
        self.beacon_seq: dict[int, SeqState] = {}      # sender -> its beacon sequence
        self.voices = VoiceWatch()                     # senders speaking with two voices
        self.notices: list[str] = []   # one-line events the process logs (and clears)
        self.latencies_ms: list[float] = []
        self.faults: list[str] = []   # one-line descriptions the process logs once each

    # ------------------------------------------------------------------ receive path
    @property
    def rejected(self) -> int:
        return self.rejections.total

    def reject(self, key: str, reason: str, detail: str = "") -> None:
        """A message for this agent was refused (counted by reason and source key)."""
        self.rejections(key, reason, detail)

    def on_clock(self, c: Clock, key: str = "world clock") -> bool:
        """Follow the world's clock (a validated Clock). False if refused as too far ahead."""
        if self.world_clock.offer(c.t, c.speed):
            return True
        self.reject(key, "future", f"clock stamped t = {c.t:g} s")
        return False

    def _clock_now(self) -> float | None:
        """The agent's sim time, as far as it knows one: its odometry's, else the world
        clock's (None before either)."""
        if self.odom is not None:
            return self.now
        return self.world_clock.t

    def _ahead(self, t: float) -> bool:
        """Whether stamp ``t`` is further after the later of the agent's clocks than the
        world clock's bound (future_s, more in a fast paced run)."""
        refs = [r for r in (self.now if self.odom is not None else None,
                            self.world_clock.t) if r is not None]
        return bool(refs) and t > max(refs) + self.world_clock.bound_s

    def receive_beacon(self, b: Beacon, wall_ns: int | None = None, key: str = "") -> str:
        """Run one validated beacon through the receive path; return what happened."""
        if b.src == self.id:
            return "self"
        key = key or f"agent {b.src}"
        if self._ahead(b.t):                     # before anything else: it changes nothing
            self.reject(key, "future", f"beacon stamped t = {b.t:g} s")
            return "rejected"
        if self._count_missed_beacons(b.src, b.seq):    # a beacon rejected below did arrive
            self._back_step(b.src, b.t)
        own = self.odom
        if own is not None and len(b.position) != len(own.position):
            self.reject(key, "dimension", f"{len(b.position)}-D beacon, {len(own.position)}-D "
                        "body")
            return "rejected"
        self.received += 1
        if b.src in self.voices:
            return "conflicted"
        if own is not None and not math.isinf(self.link.config.range_m):
            d = math.dist(b.position, own.position)
        else:
            d = 0.0
        verdict = self.link.judge(b.src, b.seq, b.t, d)
        if not verdict.delivered:
            if verdict.reason == "range":
                self.dropped_range += 1
            else:
                self.dropped_loss += 1
            return verdict.reason
        # Due by our clock, or not delayed at all: a beacon stamped after our latest
        # odometry is the sender's present (our clock only moves with our odometry, and
        # senders act at other phases), not news from the future.
        if verdict.deliver_t <= max(self.now, b.t) + _T_TOL:
            return self._deliver(b, key, wall_ns)
        self.delay.push(verdict.deliver_t, b.src, (b, key))
        return "delayed"

    def _count_missed_beacons(self, src: int, seq: int) -> bool:
        """Gaps in a sender's beacon sequence: beacons lost before the receive path (by
        the network, by Zenoh under congestion, or from a full receive ring), counted
        before the impairment so that simulated loss is not counted twice. True if the
        sequence went back (:func:`is_back_step`)."""
        state = self.beacon_seq.get(src)
        missed, self.beacon_seq[src] = sequence_gap(state, seq)
        self.missed_beacons += missed
        return is_back_step(state, seq, self.beacon_seq[src])

    def _back_step(self, src: int, stamp_t: float) -> None:
        now = self._clock_now()
        if self.voices.back_step(src, stamp_t if now is None else now):
            self._conflict_began(src, "its beacons come in two interleaved sequences")

    def on_voices(self, v: Voices) -> None:
        """The router's view of who speaks with two voices (a validated Voices)."""
        began, ended = self.voices.router_report(v.conflicted)
        sessions = dict(zip(v.conflicted, v.sessions, strict=False))
        if self.id in began:
            self.notices.append(f"another session presents this agent's certificate (the "
                                f"router sees {sessions.get(self.id, 2)}): the others ignore "
                                "this agent until it goes")
        for src in sorted(began - {self.id}):
            self._conflict_began(src, f"the router sees {sessions.get(src, 2)} sessions with "
                                      "its certificate")
        for src in sorted(ended - {self.id}):
            self.notices.append(f"agent {src} speaks with one voice again: following it")

    def _conflict_began(self, src: int, why: str) -> None:
        """``src`` speaks with two voices: forget what is held of it, ignore it from now."""
        self.table.drop(src)
        self.delay.purge(src)
        self.notices.append(f"agent {src} speaks with two voices ({why}): ignoring it")

    def _deliver(self, b: Beacon, key: str, wall_ns: int | None) -> str:
        if own_dim_mismatch(self.odom, b):
            self.reject(key, "dimension")
            return "rejected"
        now = self._clock_now()          # arrival, in the agent's sim time (see the table)
        result = self.table.offer(b, now)
        if result == "outdated":
            self.outdated += 1
        elif result in ("new", "updated") and len(self.latencies_ms) < _LATENCY_CAP:
            now_ns = time.time_ns() if wall_ns is None else wall_ns
            self.latencies_ms.append(max(0.0, (now_ns - b.wall_ns) / 1e6))
        return result

    def peer_departed(self, agent_id: int) -> None:
        """That agent's liveliness token went away: drop it now."""
        if agent_id == self.id:
            return
        self.table.depart(agent_id, self.now)
        self.delay.purge(agent_id)
        self.link.forget(agent_id)
        self.beacon_seq.pop(agent_id, None)   # its absence is not loss
        self.voices.depart(agent_id)          # a new stream from it is one voice

    def apply_netem(self, msg: Netem) -> bool:
        """Apply a run-time impairment change addressed to everyone or to this agent."""
        if msg.target is not None and msg.target != self.id:
            return False
        cfg = self.base_impairment if msg.reset else self.link.config
        self.link.set_config(msg.update.apply(cfg))
        self.netem_nonce = msg.nonce
        self.next_status_t = -math.inf   # acknowledge in the next status
        return True

    # ------------------------------------------------------------------ acting
    def admit_odometry(self, odom: Odometry, key: str = "odometry") -> bool:
        """Whether ``odom`` may become this agent's odometry: its body's, and not stamped
        more than future_s after the world clock (refusals are counted)."""
        if odom.body != self.id:
            self.reject(key, "body", f"odometry of body {odom.body}")
            return False
        world_t = self.world_clock.t
        if world_t is not None and odom.t > world_t + self.world_clock.bound_s:
            self.reject(key, "future", f"odometry stamped t = {odom.t:g} s, the world "
                        f"clock is at {world_t:g} s")
            return False
        return True

    def on_odometry(self, odom: Odometry, wall_ns: int | None = None,
                    key: str = "odometry") -> Actions:
        """Take the body's odometry; act if a control period has elapsed."""
        if not self.admit_odometry(odom, key):
            return Actions()
        if odom.kind != self.p.kind:
            msg = f"odometry says body kind {odom.kind!r}, agent is {self.p.kind!r}"
            if msg not in self.faults:
                self.faults.append(msg)
            return Actions()
        world_t = self.world_clock.t
        missed, self.odom_seq = sequence_gap(self.odom_seq, odom.seq)
        self.missed_odometry += missed
        last = self.last_command
        if last is not None and abs(odom.t - last.t) <= _T_TOL:
            # The world sent this time again (it is waiting in lockstep): re-send.
            return Actions(command=last)
        if odom.t + _T_TOL < self.now:
            if world_t is None or self.now <= world_t + self.world_clock.bound_s:
                return Actions()                  # an older odometry, out of order
            self._resync()                        # our clock is ahead of the world's
        self.odom = odom
        self.now = odom.t
        if self.now + _T_TOL < self.next_control_t:
            return Actions()
        return self._act(wall_ns)

    def _resync(self) -> None:
        """The agent's own clock was found ahead of the world's (it took a forged first
        odometry before the world clock was heard, or the world restarted): start over
        from the next odometry, on the world's time."""
        self.next_control_t = self.next_beacon_t = self.next_status_t = -math.inf
        self.last_command = None

    def _act(self, wall_ns: int | None) -> Actions:
        odom = self.odom
        assert odom is not None
        now = self.now
        for b, key in self.delay.pop_due(now + _T_TOL):
            self._deliver(b, key, wall_ns)
        dim = len(odom.position)
        if self.table.dim_unchecked:
            # Beacons that arrived before the first odometry could not be checked then.
            for i in self.table.ids():
                held = self.table.get(i)
                if held is None:
                    continue
                if len(held.position) != dim:
                    self.table.drop(i)
                    self.reject(f"agent {i}", "dimension")
                elif self._ahead(held.t):
                    self.table.drop(i)
                    self.reject(f"agent {i}", "future", f"beacon stamped t = {held.t:g} s")
            self.table.cap_arrivals(now)
            self.table.dim_unchecked = False
        self.expired += len(self.table.expire(now))
        for src in sorted(self.voices.expire(now)):
            self.notices.append(f"agent {src} speaks with one voice again: following it")
        own = np.asarray(odom.position, dtype=np.float64)
        ids, positions = self.table.snapshot(dim)
        gains = self.gains if self.gains.size == self.p.L else float(self.gains[0])
        point = self.spec.guidance_point
        if point is None:
            uc, chosen = guidance_and_neighbours(own, positions, self.p.eps_m, self.p.L, gains)
        else:   # e.g. fixed wing: the guidance runs on orbit centres (rdv.kinds)
            vel = np.array([self.table.get(int(i)).velocity for i in ids],
                           dtype=np.float64).reshape(len(ids), dim)
            own_v = np.asarray(odom.velocity, dtype=np.float64)
            uc, chosen = guidance_and_neighbours(
                point(own[None, :], own_v[None, :], self.control_params)[0],
                point(positions, vel, self.control_params), self.p.eps_m, self.p.L, gains)
        keep = None
        if self.separation is not None:     # every agent heard counts, not only the L
            keep = clearance(own, positions, self.separation)
            uc = keep_separation(uc, keep)
        view = OdomView(t=now, position=own,
                        velocity=np.asarray(odom.velocity, dtype=np.float64),
                        heading=odom.heading, aux=np.asarray(odom.aux, dtype=np.float64))
        u, self.control_state = self.spec.command(uc, view, self.control_params,
                                                  self.control_state, keep)
        self.last_neighbours = tuple(int(i) for i in ids[chosen])
        self.next_control_t = next_instant(now, self.p.control_phase_s,
                                           self.p.control_period_s)
        out = Actions()
        if now + _T_TOL >= self.next_beacon_t:
            self.next_beacon_t = now + self.p.beacon_period_s
            out.beacon = Beacon(src=self.id, seq=self._next("beacon"), t=now, kind=self.p.kind,
                                position=odom.position, velocity=odom.velocity,
                                heading=odom.heading, wall_ns=time.time_ns())
            self.sent += 1
            out.links = Links(src=self.id, seq=self._next("links"), t=now,
                              neighbours=self.last_neighbours,
                              guidance=tuple(float(x) for x in uc))
        if now + _T_TOL >= self.next_status_t:
            self.next_status_t = now + 1.0 / self.p.status_rate_hz
            out.status = self.status()
        out.command = Command(src=self.id, seq=self._next("cmd"), t=now, kind=self.p.kind,
                              u=tuple(float(x) for x in u), next_t=self.next_control_t)
        self.last_command = out.command
        return out

    def status(self, final: bool = False) -> AgentStatus:
        lat = self.latencies_ms
        p50 = p99 = None
        if lat:
            arr = np.asarray(lat)
            p50, p99 = (float(x) for x in np.percentile(arr, [50.0, 99.0]))
        self.latencies_ms = []
        return AgentStatus(src=self.id, seq=self._next("status"), t=self.now, kind=self.p.kind,
                           sent=self.sent, received=self.received,
                           dropped_loss=self.dropped_loss, dropped_range=self.dropped_range,
                           rejected=self.rejected, outdated=self.outdated,
                           expired=self.expired, missed_beacons=self.missed_beacons,
                           missed_odometry=self.missed_odometry,
                           table=self.table.ids(),
                           neighbours=self.last_neighbours, latency_p50_ms=p50,
                           latency_p99_ms=p99, impairment=self.link.config,
                           netem_nonce=self.netem_nonce, final=final,
                           rejections=self.rejections.counts(), stale_s=self.p.stale_s,
                           rate_hz=self.p.rate_hz,
                           conflicted=tuple(sorted(self.voices.conflicted - {self.id})))

    def _next(self, stream: str) -> int:
        n = self.seq[stream]
        self.seq[stream] = n + 1
        return n

    def counters(self) -> Mapping[str, int]:
        return {"sent": self.sent, "received": self.received, "dropped_loss": self.dropped_loss,
                "dropped_range": self.dropped_range, "rejected": self.rejected,
                "outdated": self.outdated, "expired": self.expired,
                "missed_beacons": self.missed_beacons, "missed_odometry": self.missed_odometry}


def own_dim_mismatch(odom: Odometry | None, b: Beacon) -> bool:
    return odom is not None and len(b.position) != len(odom.position)
