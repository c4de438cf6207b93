"""The monitor's loop (:class:`Watch`): what it subscribes to, one frame, when it stops,
and its summary. :mod:`rdv.monitor.node` builds its config and opens the recording.

Per frame (``hz`` a wall second): the clock first, then the newest valid sample of every
high-rate key pulled from Zenoh's buffers (beacons, links, commands, statuses, vehicle
statuses), the swarm's frame drawn, then the metrics rows that came meanwhile (every
row is plotted), and the swarm-wide series logged on a change (alive tokens, the
impairment, isolated agents) or at their cadence (beacon counters, the swarm's loss).
An agent that speaks with two voices (the router's word, or its neighbours':
:mod:`rdv.comms.voices`) is named on its own log when that begins and ends.
"""

from __future__ import annotations

import math
import resource
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from rdv.comms import keys
from rdv.comms.inbox import Inbox
from rdv.comms.messages import (
    AgentStatus,
    Beacon,
    Clock,
    Command,
    Links,
    Metrics,
    VehicleStatus,
    Voices,
)
from rdv.comms.output import viewer_command, write_json
from rdv.comms.receive import ClockFollower, receive
from rdv.comms.session import Bus
from rdv.comms.voices import ConflictLog
from rdv.monitor.swarm_view import (
    LossWindow,
    SwarmState,
    Trails,
    impairment_ranges,
    isolated_count,
)

if TYPE_CHECKING:
    import logging

    from rdv.monitor.node import MonitorConfig
    from rdv.monitor.rerun_log import MonitorLog, WebViewer

__all__ = ["Watch", "newest_valid"]

_SIGNAL_GRACE_S = 1.5       # after SIGINT/SIGTERM, while the world and agents stop too
_WORLD_GONE_GRACE_S = 3.0   # --exit-with-world: for the agents' final statuses
_KEEP = 100_000              # per-frame figures kept for the summary (hours at 10 Hz)


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _med(values) -> float | None:
    return float(np.median(list(values))) if len(values) else None


def newest_valid(key: str, cls: type, payloads: list[bytes], reject, clock: ClockFollower):
    """The newest valid ``cls`` among one key's samples (newest first: older ones behind a
    valid one are superseded unread), refusing those from another sender or stamped more
    than the clock's bound ahead of it."""
    for payload in reversed(payloads):
        msg = receive(key, payload, cls, reject)
        if msg is None:
            continue
        if clock.ahead(msg.t):
            reject(key, "future", f"stamped t = {msg.t:g} s")
            continue
        return msg
    return None


class _Lags:
    """Beacon lags, wall: publish → pulled for a frame (per frame its median and 99th
    percentile) and publish → drawn; and each frame's CPU."""

    def __init__(self) -> None:
        self.pulled_ms: list[float] = []
        self.p50: deque[float] = deque(maxlen=_KEEP)
        self.p99: deque[float] = deque(maxlen=_KEEP)
        self.shown_ms: deque[float] = deque(maxlen=_KEEP)
        self.frame_cpu_ms: deque[float] = deque(maxlen=_KEEP)

    def end_frame(self, cpu_ms: float) -> None:
        if self.pulled_ms:
            self.p50.append(float(np.median(self.pulled_ms)))
            self.p99.append(float(np.percentile(self.pulled_ms, 99)))
            self.pulled_ms.clear()
        self.frame_cpu_ms.append(cpu_ms)

    def stats(self) -> dict[str, float | None]:
        # per frame the median (p99) of the beacons taken since the previous frame, then
        # the median of those over frames; first/last quarter of the run likewise
        p50 = list(self.p50)
        q = len(p50) // 4
        return {"lag_ms_p50": _med(p50), "lag_ms_p99": _med(self.p99),
                "lag_ms_p50_first_quarter": _med(p50[:q]),
                "lag_ms_p50_last_quarter": _med(p50[-q:] if len(p50) >= 4 else []),
                "shown_lag_ms_p50": _med(self.shown_ms),
                "frame_cpu_ms_p50": _med(self.frame_cpu_ms)}


class _SwarmSeries:
    """What is logged for the swarm as a whole on a change or at a cadence: alive tokens,
    the impairment in force, isolated agents, each agent's beacon counters and the
    swarm's fraction of beacons dropped."""

    def __init__(self, out: MonitorLog, counters_every_s: float) -> None:
        self.out = out
        self.every_s = counters_every_s
        self.alive_logged = -1
        self.imp_logged: dict[str, tuple[float, float]] = {}
        self.imp_due = 0.0
        self.isolated_logged = -1
        self.due: dict[int, float] = {}
        self.seq: dict[int, int] = {}
        self.neighbours: dict[int, int] = {}
        self.losses = LossWindow()
        self.swarm_loss_due = 0.0

    def log(self, st: SwarmState, now: float) -> None:
        out = self.out
        n_alive = st.alive_count()
        if n_alive != self.alive_logged:
            out.alive_tokens(st.t, n_alive)
            self.alive_logged = n_alive
        statuses = [a.status for a in st.agents.values() if a.status is not None and a.alive]
        ranges = impairment_ranges(s.impairment for s in statuses)
        if ranges and (ranges != self.imp_logged or now >= self.imp_due):
            out.impairment(st.t, ranges)       # on a change, and once a second
            self.imp_logged = ranges
            self.imp_due = now + 1.0
        n_isolated = isolated_count(statuses)
        if statuses and n_isolated != self.isolated_logged:
            out.isolated(st.t, n_isolated)
            self.isolated_logged = n_isolated
        self.counters(st, now, self.every_s)
        if now >= self.swarm_loss_due:
            self.swarm_loss_due = now + self.every_s
            if (loss := self.losses.swarm()) is not None:
                out.swarm_loss(st.t, loss)

    def final(self, st: SwarmState) -> None:
        """The latest counters of every agent, whatever the throttle."""
        self.counters(st, math.inf, 0.0)
        if (loss := self.losses.swarm()) is not None:
            self.out.swarm_loss(st.t, loss)

    def counters(self, st: SwarmState, now: float, every_s: float) -> None:
        """Log each agent's beacon counters, the fraction it dropped since and its
        neighbour count: a new status, at most every ``every_s`` wall seconds per agent,
        but at once when its neighbour count changed (who is isolated must not wait for
        the next sample: a short run may have none) and for its final status."""
        for a in st.agents.values():
            s = a.status
            if s is None or self.seq.get(a.agent_id) == s.seq:
                continue
            n = None if s.final else len(s.table)
            if (now < self.due.get(a.agent_id, 0.0) and not s.final
                    and n == self.neighbours.get(a.agent_id)):
                continue
            self.out.beacons(s.t, a.agent_id, s.received, s.dropped,
                             self.losses.agent(a.agent_id, s.received, s.dropped), n)
            self.due[a.agent_id] = now + every_s
            self.seq[a.agent_id] = s.seq
            if n is not None:
                self.neighbours[a.agent_id] = n


class Watch:
    """The monitor's loop over one swarm, drawing into a :class:`MonitorLog`."""

    def __init__(self, config: MonitorConfig, out: MonitorLog, log: logging.Logger) -> None:
        self.config = config
        self.out = out
        self.inbox = Inbox(config.parent_pid, logger=log)
        self.st = SwarmState(default_eps_m=config.eps_m, eps_by_id=dict(config.eps_by_id))
        self.trails = Trails(every_s=config.trail_every_s)
        self.bad = self.inbox.rejections
        self.clock = ClockFollower(config.future_s)
        self.series = _SwarmSeries(out, config.counters_every_s)
        self.lags = _Lags()
        self.metrics_rows: list[Metrics] = []   # since the last frame, in sim-time order
        self.said_bounds: set[tuple[str, int]] = set()   # (bounded|failed, body) said
        self.vehicles: dict[int, VehicleStatus] = {}
        self.voices = ConflictLog()
        self.world_seen = self.world_up = False
        self.n_msgs = self.frames = self.behind = 0
        self.stop: str | None = None

    # ------------------------------------------------------------------ callbacks

    def reject(self, key: str, reason: str, detail: str = "") -> None:
        """Counted and logged once per key, to stderr and the recording's monitor/log."""
        first = key not in self.bad.by_source
        self.bad(key, reason, detail)
        if first:
            self.out.monitor_text(self.st.t, "WARN", f"bad message from {key}: {reason} "
                                  f"{detail} (further ones from there are only counted)")

    def on_metrics(self, key: str, m: Metrics) -> None:
        if self.clock.ahead(m.t):
            self.reject(key, "future", f"metrics stamped t = {m.t:g} s")
        elif not self.metrics_rows or m.t > self.metrics_rows[-1].t:
            self.metrics_rows.append(m)

    def on_voices(self, key: str, v: Voices) -> None:
        self.voices.router(v)

    def on_alive(self, key: str, alive: bool) -> None:
        i = keys.agent_id_from_key(key)
        if i is not None:
            self.st.on_alive(i, bool(alive))
            if not alive:
                self.out.agent_text(self.st.t, i, "INFO", "left the swarm (liveliness "
                                                         "token gone)")

    def on_world(self, key: str, alive: bool) -> None:
        self.world_up = bool(alive)
        self.world_seen = self.world_seen or self.world_up
        self.out.monitor_text(self.st.t, "INFO", f"world {'up' if alive else 'gone'}")

    # ------------------------------------------------------------------ the loop

    def subscribe(self, bus: Bus) -> None:
        """High-rate keys are pulled once per frame from buffers inside Zenoh (the newest
        samples kept): no Python on Zenoh's threads for them, no backlog to fall behind
        on. Metrics (every row is plotted) and liveliness come through the inbox."""
        sw, cap, inbox = self.config.swarm, self.config.buffer, self.inbox
        self.pulls = [(cls, bus.subscribe_newest(k, cap)) for cls, k in (
            (Beacon, keys.beacons_all(sw)), (Links, keys.links_all(sw)),
            (Command, keys.cmds_all(sw)), (AgentStatus, keys.statuses_all(sw)),
            (VehicleStatus, keys.vehicles_all(sw)))]
        self.clock_pull = bus.subscribe_newest(keys.clock(sw), 64)
        bus.subscribe(keys.metrics(sw), inbox.messages(Metrics, self.on_metrics, self.reject))
        bus.subscribe(keys.router_voices(sw), inbox.messages(Voices, self.on_voices,
                                                             self.reject))
        bus.subscribe_liveliness(keys.alive_all(sw), inbox.raw(self.on_alive))
        bus.subscribe_liveliness(keys.world_alive(sw), inbox.raw(self.on_world))

    def _run(self) -> None:
        """Frames until a stop condition (:meth:`_stop_due`); the final counters."""
        period = 1.0 / self.config.hz
        signalled: tuple[str, float] | None = None
        world_gone_at: float | None = None
        next_frame = time.monotonic() + period
        while self.stop is None:
            inbox = self.inbox
            self.n_msgs += inbox.drain(timeout_s=max(0.0, next_frame - time.monotonic()))
            if inbox.stop_requests and signalled is None:
                signalled = (inbox.stop_reason or "", time.monotonic())
            if signalled is not None and (inbox.stop_requests > 1 or not self._swarm_up()):
                self.stop = signalled[0]       # a second signal, or nothing to wait for
            now = time.monotonic()
            if now < next_frame and self.stop is None:
                continue
            c0 = time.process_time()
            self.frame(now)
            self.lags.end_frame((time.process_time() - c0) * 1e3)
            now = time.monotonic()
            next_frame += period
            if next_frame < now:                     # a frame took longer than the period
                self.behind += 1
                next_frame = now + period
            if self.config.exit_with_world and self.world_seen and not self.world_up:
                world_gone_at = world_gone_at if world_gone_at is not None else now
            self.stop = self.stop or self._stop_due(now, signalled, world_gone_at)
        self.series.final(self.st)

    def _swarm_up(self) -> bool:
        return self.world_up or bool(self.st.alive_count())

    def _stop_due(self, now: float, signalled: tuple[str, float] | None,
                  world_gone_at: float | None) -> str | None:
        if self.inbox.stop_reason == "parent exited":
            return "launcher gone"
        if world_gone_at is not None and (self.st.alive_count() == 0
                                          or now - world_gone_at > _WORLD_GONE_GRACE_S):
            return "world gone"
        if signalled is not None and (not self._swarm_up()
                                      or now - signalled[1] > _SIGNAL_GRACE_S):
            # stopped by a signal: a short grace while the swarm stops with it (rdv up
            # signals everyone at once), for the agents' final statuses and departures
            return signalled[0]
        if self.config.duration_s is not None and now - self.wall0 >= self.config.duration_s:
            return "duration"
        return None

    def frame(self, now: float) -> None:
        """One frame: the clock, the newest samples, the drawing, the series."""
        st = self.st
        for key, payload in self.clock_pull.drain():
            self.n_msgs += 1
            c = receive(key, payload, Clock, self.reject)
            if c is not None and not self.clock.offer(c.t, c.speed):
                self.reject(key, "future", f"clock stamped t = {c.t:g} s")
        if self.clock.t is not None:
            st.on_clock(self.clock.t)
        self._take_samples()
        self._name_two_voices()
        self._draw()
        for i, age in st.newly_silent(self.config.command_timeout_s):
            self.out.agent_text(st.t, i, "WARN", f"no command for {age:.2f} s sim: the "
                                                 "world steps its body with the failsafe "
                                                 "command")
        self._log_metrics()
        self.series.log(st, now)

    def _name_two_voices(self) -> None:
        began, ended = self.voices.update(self.st.t)
        for i in sorted(began):
            self.out.agent_text(self.st.t, i, "WARN", f"speaks with two voices "
                                f"({self.voices.describe(i)}): its neighbours ignore it")
        for i in sorted(ended):
            self.out.agent_text(self.st.t, i, "INFO", "speaks with one voice again: its "
                                                      "neighbours follow it")

    def _take_samples(self) -> None:
        """The newest valid sample of every high-rate key, into the swarm's state."""
        by_key: dict[str, tuple[type, list[bytes]]] = {}
        for cls, pull in self.pulls:
            for key, payload in pull.drain():
                self.n_msgs += 1
                by_key.setdefault(key, (cls, []))[1].append(payload)
        got_ns = time.time_ns()
        st = self.st
        for key, (cls, payloads) in by_key.items():
            msg = newest_valid(key, cls, payloads, self.reject, self.clock)
            if msg is None:
                continue
            if type(msg) is Beacon:
                st.on_beacon(msg)
                if msg.wall_ns:
                    self.lags.pulled_ms.append((got_ns - msg.wall_ns) / 1e6)
            elif type(msg) is Links:
                st.on_links(msg)
            elif type(msg) is Command:
                if st.on_command(msg):
                    self.out.agent_text(st.t, msg.src, "INFO", "commanding again "
                                                               "(failsafe over)")
            elif type(msg) is VehicleStatus:
                held = self.vehicles.get(msg.src)
                if held is None or (msg.t, msg.seq) >= (held.t, held.seq) or msg.final:
                    self.vehicles[msg.src] = msg
            else:
                self.voices.status(msg)
                for level, text in st.on_status(msg):
                    self.out.agent_text(msg.t, msg.src, level, text)

    def _draw(self) -> None:
        f = self.st.frame()
        if not len(f):
            return
        self.out.frame(f, self.trails)
        if self.config.loiter_radius_m:
            self.out.aircraft(f, self.config.loiter_radius_m, self.vehicles, self.st.t)
        self.frames += 1
        w = f.beacon_wall_ns[f.fresh & (f.beacon_wall_ns > 0)]
        if w.size:
            self.lags.shown_ms.append(float(np.median(time.time_ns() - w)) / 1e6)

    def _log_metrics(self) -> None:
        rows = self.metrics_rows
        if not rows:
            return
        out = self.out
        out.metrics([m.t for m in rows], [m.dxm for m in rows], [m.diameter for m in rows],
                    [float(m.alive) for m in rows])
        sized = [m for m in rows if m.gap is not None]
        out.contacts([m.t for m in sized], [m.gap for m in sized],
                     [float(m.contacts) for m in sized])
        for m in sized:
            for i, j in m.contact_pairs:
                for a, b in ((i, j), (j, i)):
                    out.agent_text(m.t, a, "WARN", f"in contact with agent {b}")
        self._say_bounds(rows)
        rows.clear()

    def _say_bounds(self, rows: list[Metrics]) -> None:
        """One line on an agent's log when the world first says its body was held to the
        speed bound, or failed (left the world)."""
        for m in rows:
            for what, ids, text in (("bounded", m.bounded, "commanded beyond the world's "
                                     "speed bound: its body is held to it"),
                                    ("failed", m.failed, "its body failed: it left the "
                                     "world (removed)")):
                for i in ids:
                    if (what, i) not in self.said_bounds:
                        self.said_bounds.add((what, i))
                        self.out.agent_text(m.t, i, "WARN", text)

    # ------------------------------------------------------------------ the whole run

    def watch(self, bus: Bus) -> dict[str, Any]:
        """Subscribe, say so, run until stopped; returns the summary."""
        self.wall0 = time.monotonic()
        cpu0 = _cpu_s()
        self.subscribe(bus)
        # On stdout, at any log level: rdv up waits for this line before starting the world.
        print(f"rdv monitor: watching swarm {self.config.swarm!r} ({self.config.session.mode}"
              f", {self.config.hz:g} Hz frames)", flush=True)
        self._run()
        return self._stats(time.monotonic() - self.wall0, _cpu_s() - cpu0)

    def _stats(self, wall: float, cpu: float) -> dict[str, Any]:
        bad = self.bad
        return {
            "swarm": self.config.swarm, "stop": self.stop, "wall_s": wall, "cpu_s": cpu,
            "cpu_fraction": cpu / wall if wall > 0 else 0.0, "frames": self.frames,
            "messages": self.n_msgs, "bad_messages": bad.total, "rejected": bad.by_reason,
            "rejected_by_source": bad.by_source, "agents_seen": len(self.st.agents),
            "frames_behind": self.behind, **self.lags.stats(),
            "rrd": str(self.config.rrd) if self.config.rrd else None,
        }

    def report(self, stats: dict[str, Any]) -> None:
        """The one-line summary on stdout (and ``--stats-json``)."""
        rrd = self.config.rrd
        lag = "-" if stats["lag_ms_p50"] is None else f"{stats['lag_ms_p50']:.1f} ms"
        print(f"rdv monitor: stopped ({self.stop}): {self.frames} frames, {self.n_msgs} "
              f"messages ({self.bad.total} bad), {len(self.st.agents)} agents, CPU "
              f"{100 * stats['cpu_fraction']:.0f} %, beacon lag median {lag}"
              + (f"; open it with: {viewer_command(rrd)}" if rrd else ""), flush=True)
        if self.config.stats_json is not None:
            write_json(stats, self.config.stats_json)


def announce(config: MonitorConfig, web: WebViewer | None) -> None:
    """Say where to look: the web viewer's URL, the recording's file."""
    if web is not None:
        wild = config.bind in ("0.0.0.0", "::", "")
        print(f"rdv monitor: web viewer at {web.url}  (open it in a browser"
              + (", from another host with this host's address" if wild else "")
              + f"; a native viewer: {viewer_command(web.grpc_url)})", flush=True)
    if config.rrd is not None:
        print(f"rdv monitor: recording swarm {config.swarm!r} to {config.rrd}  (open it "
              f"with: {viewer_command(config.rrd)})", flush=True)
