"""``rdv monitor --swarm NAME [--spawn | --connect URL | --rrd FILE.rrd | --serve [--bind ADDR]]``

The swarm in Rerun. The monitor is an observer like any other: it subscribes to the
swarm's keys (beacons, links, commands, statuses, metrics, clock, liveliness) and has no
other access to the processes. Once per frame period (wall clock, ``--hz``, default
10) it pulls the high-rate samples (beacons, links, commands, statuses, clock) that
Zenoh buffered meanwhile (no Python runs on Zenoh's threads for them, and there is no
backlog to fall behind on), keeps the newest per key, decodes only those into a
:class:`rdv.monitor.swarm_view.SwarmState` and logs one frame on the ``sim_time`` timeline
through :mod:`rdv.monitor.rerun_log` (batches: one call per entity per frame, whatever the
number of messages). Metrics (every row is plotted) and liveliness come by callbacks,
which only enqueue on the monitor's typed inbox (:class:`rdv.comms.inbox.Inbox`). For
each key it keeps the newest *valid* sample (it decodes newest first until one is valid),
from the key's owner and not stamped more than ``future_s`` after the world clock it
follows (:class:`rdv.comms.receive.ClockFollower`), so junk cannot hide an agent nor a
forged stamp pin one or the timeline. Per-agent beacon counters, with the fraction of
beacons each dropped since and the size of its neighbour table, are logged at most once per
``--counters-every`` wall seconds per agent, and the swarm's fraction dropped as often; the
number of isolated agents (empty tables) on each change; warnings (stale neighbours, rejected
beacons, missed odometry, isolation, failsafe, restarts) go to each agent's text log as
they happen.

Sinks (any combination; when none is given, ``--rrd`` the swarm's file in the recordings
directory, :func:`rdv.comms.output.default_recording`):
``--rrd FILE`` writes a recording, ``--spawn`` starts a local viewer, ``--connect URL``
(or ``--viewer URL``) streams to a viewer (``rerun+http://HOST:9876/proxy``; Zenoh
endpoints such as ``tcp/HOST:PORT`` given to ``--connect`` still go to Zenoh), ``--serve``
serves Rerun's web viewer (:class:`rdv.monitor.rerun_log.WebViewer`: HTTP and the gRPC
proxy it reads, bound to loopback unless ``--bind`` says otherwise) and prints the URL to
open in a browser, and the proxy's for a native viewer (``rerun URL``).

Refused samples are counted by reason and source key (in the summary) and logged once per
key; they never stop the monitor.
It stops on SIGINT/SIGTERM (up to 1.5 s later, while the world and the agents it sees
stop too; at once on a second signal or when there are none), when its launcher
(``rdv up``) dies, after ``--duration`` wall seconds, or (``--exit-with-world``) once
the world it saw has gone (and its agents, or 3 s later); it then closes the recording
and prints a one-line summary (``--stats-json`` also writes it).
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import math
import resource
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rdv.comms import keys
from rdv.comms.config import ConfigError, field_float
from rdv.comms.inbox import Inbox
from rdv.comms.messages import AgentStatus, Beacon, Clock, Command, Links, Metrics, VehicleStatus
from rdv.comms.output import check_output_path, default_recording, viewer_command, write_json
from rdv.comms.proc import has_display, parent_pid_from_env
from rdv.comms.receive import ClockFollower, future_bound_s, receive
from rdv.comms.session import (
    Bus,
    SessionOptions,
    add_session_arguments,
    identity_of,
    options_from_args,
)
from rdv.monitor.swarm_view import (
    LossWindow,
    SwarmState,
    Trails,
    impairment_ranges,
    isolated_count,
)

if TYPE_CHECKING:
    from rdv.monitor.rerun_log import WebViewer

__all__ = ["LOG_LEVEL", "MonitorConfig", "add_arguments", "config_from_args", "main", "run"]

LOG_LEVEL = "INFO"

log = logging.getLogger("rdv.monitor")

_SIGNAL_GRACE_S = 1.5       # after SIGINT/SIGTERM, while the world and agents stop too
_KEEP = 100_000              # per-frame figures kept for the summary (hours at 10 Hz)


@dataclass(frozen=True)
class MonitorConfig:
    swarm: str
    rrd: Path | None = None
    spawn: bool = False
    connect_url: str | None = None
    serve: bool = False
    bind: str = "127.0.0.1"       # --serve: the address the web viewer listens on
    web_port: int = 0             # --serve: its HTTP port (0: a free one)
    session: SessionOptions = field(default_factory=SessionOptions)
    hz: float = 10.0
    duration_s: float | None = None
    exit_with_world: bool = False
    eps_m: float = 1.0
    eps_by_id: tuple[tuple[int, float], ...] = ()
    command_timeout_s: float = 0.5
    counters_every_s: float = 1.0
    trail_every_s: float = 0.5
    buffer: int = 16384           # samples Zenoh keeps per high-rate key expression
    stats_json: Path | None = None
    parent_pid: int | None = None
    air: bool = True
    future_s: float = future_bound_s(0.1)   # a stamp this far past the world clock: refused
    loiter_radius_m: float | None = None   # aircraft scenarios: their common orbit radius R
    body_radii: tuple[tuple[int, float], ...] = ()   # bodies with a size (the scenario's)

    def __post_init__(self) -> None:
        try:
            keys.check_swarm(self.swarm)
        except ValueError as err:
            raise ConfigError("--swarm", str(err)) from None
        field_float(self.hz, "--hz", min_value=0.0, min_exclusive=True)
        if self.duration_s is not None:
            field_float(self.duration_s, "--duration", min_value=0.0, min_exclusive=True)
        field_float(self.counters_every_s, "--counters-every", min_value=0.0)
        try:
            ipaddress.ip_address(self.bind)
        except ValueError:
            raise ConfigError("--bind", "an IP address to listen on, e.g. 127.0.0.1 or "
                              f"0.0.0.0, got {self.bind!r}") from None
        if not 0 <= self.web_port <= 65535:
            raise ConfigError("--web-port", f"a TCP port (0: a free one), got {self.web_port}")
        if self.rrd is not None and self.rrd.suffix != ".rrd":
            raise ConfigError("--rrd", f"the recording file must end in .rrd, got {self.rrd}")
        if self.connect_url is not None and "://" not in self.connect_url:
            raise ConfigError("--viewer", "a viewer URL looks like "
                              f"rerun+http://127.0.0.1:9876/proxy, got {self.connect_url!r}")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", required=True)
    p.add_argument("--scenario", default=None,
                   help="scenario TOML or name: per-agent ε and the failsafe timeout")
    s = p.add_argument_group("where the recording goes (any combination)")
    s.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="write a recording file (default when no other sink is given: "
                        "$XDG_DATA_HOME/rdv/recordings/<swarm>.rrd)")
    s.add_argument("--spawn", action="store_true", help="spawn a local Rerun viewer")
    s.add_argument("--viewer", dest="viewer_url", default=None, metavar="URL",
                   help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy "
                        "(--connect URL does the same: an address with :// is a viewer's, "
                        "one like tcp/HOST:PORT a Zenoh endpoint)")
    s.add_argument("--serve", action="store_true",
                   help="serve Rerun's web viewer and print the URL to open in a browser")
    s.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="--serve: the address it listens on (default 127.0.0.1, this "
                        "machine only; 0.0.0.0 for every interface)")
    s.add_argument("--web-port", type=int, default=0, metavar="PORT",
                   help="--serve: its HTTP port (default: a free one)")
    p.add_argument("--hz", type=float, default=10.0, help="frames per wall second (default 10)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S wall seconds")
    p.add_argument("--exit-with-world", action="store_true",
                   help="stop once the world process (seen at least once) has gone")
    p.add_argument("--counters-every", type=float, default=1.0, metavar="S",
                   help="log each agent's beacon counters at most every S wall seconds")
    p.add_argument("--stats-json", type=Path, default=None, metavar="PATH",
                   help="write the run summary (frames, messages, CPU, lag) as JSON")
    add_session_arguments(p)


def config_from_args(args: argparse.Namespace) -> MonitorConfig:
    eps, by_id, timeout, air, future, radius, radii = (1.0, (), 0.5, True, future_bound_s(0.1),
                                                      None, ())
    if args.scenario:
        from rdv.scenario import load_scenario

        scn = load_scenario(args.scenario)
        eps = scn.metrics_eps_m
        by_id = tuple((a.agent_id, a.params.eps_m) for a in scn.agents)
        timeout = scn.world.command_timeout_s
        air = scn.dim == 3
        future = scn.future_s
        radius = scn.loiter_radius_m
        radii = tuple((a.agent_id, a.radius_m) for a in scn.agents if a.radius_m > 0.0)
    # --connect takes both kinds of address: a viewer URL (it has "://") for Rerun, and
    # Zenoh endpoints (tcp/HOST:PORT) for the session.
    viewer = args.viewer_url
    urls = [c for c in args.connect if "://" in c]
    args.connect = [c for c in args.connect if "://" not in c]
    if urls:
        if len(urls) > 1 or viewer is not None:
            raise ConfigError("--connect", "give one viewer URL")
        viewer = urls[0]
    if args.spawn and not has_display():
        raise ConfigError("--spawn", "no display here (DISPLAY and WAYLAND_DISPLAY are "
                          "unset): record with --rrd FILE.rrd, or serve a web viewer with "
                          "--serve")
    # Where the results go is checked before anything starts.
    rrd = args.rrd
    if rrd is not None:
        check_output_path(rrd, "--rrd", suffix=".rrd")
    if args.stats_json is not None:
        check_output_path(args.stats_json, "--stats-json")
    default = rrd is None and not (args.spawn or viewer or args.serve)
    config = MonitorConfig(swarm=args.swarm, rrd=rrd, spawn=args.spawn,
                         connect_url=viewer, serve=args.serve, bind=args.bind,
                         web_port=args.web_port,
                         session=options_from_args(args, identity_of("monitor", args.swarm),
                                                   reader=True),
                         hz=args.hz, duration_s=args.duration,
                         exit_with_world=args.exit_with_world, eps_m=eps, eps_by_id=by_id,
                         command_timeout_s=timeout, counters_every_s=args.counters_every,
                         stats_json=args.stats_json, parent_pid=parent_pid_from_env(),
                         air=air, future_s=future, loiter_radius_m=radius,
                         body_radii=radii)
    if default:               # the recordings directory is made once the rest is valid
        rrd = check_output_path(default_recording(args.swarm), "--rrd", make_parents=True)
        config = replace(config, rrd=rrd)
    return config


def main(args: argparse.Namespace) -> int:
    return run(config_from_args(args))


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run(config: MonitorConfig) -> int:
    """Watch the swarm until stopped; returns 0."""
    from rdv.monitor import rerun_log

    sw = config.swarm
    spec = rerun_log.SinkSpec(rrd=config.rrd, spawn=config.spawn, connect=config.connect_url,
                              serve=config.serve, bind=config.bind, web_port=config.web_port)
    try:
        rec, web = rerun_log.open_recording(spec, air=config.air, name=f"rdv swarm {sw}")
    except ConnectionError as err:                 # the web viewer could not listen
        raise ConfigError("--serve", str(err)) from None
    try:
        return _watch(config, rec, web)
    finally:
        if web is not None:
            web.close()


def _watch(config: MonitorConfig, rec: Any, web: WebViewer | None) -> int:
    """The monitor's loop, drawing into ``rec`` (a Rerun recording stream)."""
    from rdv.monitor import rerun_log

    sw = config.swarm
    out = rerun_log.MonitorLog(rec, air=config.air, body_radii_m=dict(config.body_radii))
    if web is not None:
        wild = config.bind in ("0.0.0.0", "::", "")
        print(f"rdv monitor: web viewer at {web.url}  (open it in a browser"
              + (", from another host with this host's address" if wild else "")
              + f"; a native viewer: {viewer_command(web.grpc_url)})", flush=True)
    if config.rrd is not None:
        print(f"rdv monitor: recording swarm {sw!r} to {config.rrd}  (open it with: "
              f"{viewer_command(config.rrd)})", flush=True)
    inbox = Inbox(config.parent_pid, logger=log)
    st = SwarmState(default_eps_m=config.eps_m, eps_by_id=dict(config.eps_by_id))
    trails = Trails(every_s=config.trail_every_s)
    bad = inbox.rejections
    clock = ClockFollower(config.future_s)

    def reject(key: str, reason: str, detail: str = "") -> None:
        """Counted and logged once per key, to stderr and the recording's monitor/log."""
        first = key not in bad.by_source
        bad(key, reason, detail)
        if first:
            out.monitor_text(st.t, "WARN", f"bad message from {key}: {reason} {detail} "
                                           "(further ones from there are only counted)")

    try:
        bus = Bus(config.session)
    except BaseException:
        out.close()          # the file still gets its footer
        raise
    n_msgs = 0
    frames = 0
    lags_ms: list[float] = []          # beacon publish → pulled for this frame (wall)
    lag_p50: deque[float] = deque(maxlen=_KEEP)   # per frame: median of those
    lag_p99: deque[float] = deque(maxlen=_KEEP)   # per frame: 99th percentile
    shown_ms: deque[float] = deque(maxlen=_KEEP)  # per frame, median publish → drawn
    frame_cpu_ms: deque[float] = deque(maxlen=_KEEP)
    behind = 0
    period = 1.0 / config.hz
    wall0 = time.monotonic()
    cpu0 = _cpu_s()
    stop = None
    metrics_rows: list[Metrics] = []   # since the last frame, in sim-time order
    said_bounds: set[tuple[str, int]] = set()   # (what, body) already on the agent's log
    world = {"seen": False, "up": False}

    def on_metrics(key: str, m: Metrics) -> None:
        if clock.ahead(m.t):
            reject(key, "future", f"metrics stamped t = {m.t:g} s")
        elif not metrics_rows or m.t > metrics_rows[-1].t:
            metrics_rows.append(m)

    def on_alive(key: str, alive: bool) -> None:
        i = keys.agent_id_from_key(key)
        if i is not None:
            st.on_alive(i, bool(alive))
            if not alive:
                out.agent_text(st.t, i, "INFO", "left the swarm (liveliness token gone)")

    def on_world(key: str, alive: bool) -> None:
        world["up"] = bool(alive)
        world["seen"] = world["seen"] or world["up"]
        out.monitor_text(st.t, "INFO", f"world {'up' if alive else 'gone'}")

    try:
        # High-rate keys are pulled once per frame from buffers inside Zenoh (the newest
        # samples kept): no Python on Zenoh's threads for them, no backlog to fall behind
        # on. Metrics (every row is plotted) and liveliness come through the inbox.
        cap = config.buffer
        pulls = [(cls, bus.subscribe_newest(k, cap)) for cls, k in (
            (Beacon, keys.beacons_all(sw)), (Links, keys.links_all(sw)),
            (Command, keys.cmds_all(sw)), (AgentStatus, keys.statuses_all(sw)),
            (VehicleStatus, keys.vehicles_all(sw)))]
        vehicles: dict[int, VehicleStatus] = {}
        clock_pull = bus.subscribe_newest(keys.clock(sw), 64)
        bus.subscribe(keys.metrics(sw), inbox.messages(Metrics, on_metrics, reject))
        bus.subscribe_liveliness(keys.alive_all(sw), inbox.raw(on_alive))
        bus.subscribe_liveliness(keys.world_alive(sw), inbox.raw(on_world))
        # On stdout, at any log level: rdv up waits for this line before starting the world.
        print(f"rdv monitor: watching swarm {sw!r} ({config.session.mode}, {config.hz:g} Hz "
              "frames)", flush=True)
        imp_logged: dict[str, tuple[float, float]] = {}
        imp_due = 0.0
        isolated_logged = -1
        counters_due: dict[int, float] = {}
        counters_seq: dict[int, int] = {}
        counters_nbrs: dict[int, int] = {}
        losses = LossWindow()
        swarm_loss_due = 0.0
        world_gone_at: float | None = None
        signalled: tuple[str, float] | None = None
        alive_logged = -1
        next_frame = time.monotonic() + period
        while stop is None:
            n_msgs += inbox.drain(timeout_s=max(0.0, next_frame - time.monotonic()))
            if inbox.stop_requests and signalled is None:
                signalled = (inbox.stop_reason or "", time.monotonic())
            if signalled is not None and (inbox.stop_requests > 1 or not (
                    world["up"] or st.alive_count())):
                stop = signalled[0]            # a second signal, or nothing to wait for
            now = time.monotonic()
            if now < next_frame and stop is None:
                continue
            # ---- one frame
            c0 = time.process_time()
            for key, payload in clock_pull.drain():
                n_msgs += 1
                c = receive(key, payload, Clock, reject)
                if c is not None and not clock.offer(c.t, c.speed):
                    reject(key, "future", f"clock stamped t = {c.t:g} s")
            if clock.t is not None:
                st.on_clock(clock.t)
            by_key: dict[str, tuple[type, list[bytes]]] = {}
            for cls, pull in pulls:
                for key, payload in pull.drain():
                    n_msgs += 1
                    by_key.setdefault(key, (cls, []))[1].append(payload)
            got_ns = time.time_ns()
            for key, (cls, payloads) in by_key.items():
                msg = _newest_valid(key, cls, payloads, reject, clock)
                if msg is None:
                    continue
                if type(msg) is Beacon:
                    st.on_beacon(msg)
                    if msg.wall_ns:
                        lags_ms.append((got_ns - msg.wall_ns) / 1e6)
                elif type(msg) is Links:
                    st.on_links(msg)
                elif type(msg) is Command:
                    if st.on_command(msg):
                        out.agent_text(st.t, msg.src, "INFO", "commanding again (failsafe "
                                                              "over)")
                elif type(msg) is VehicleStatus:
                    held = vehicles.get(msg.src)
                    if held is None or (msg.t, msg.seq) >= (held.t, held.seq) or msg.final:
                        vehicles[msg.src] = msg
                else:
                    for level, text in st.on_status(msg):
                        out.agent_text(msg.t, msg.src, level, text)
            f = st.frame()
            if len(f):
                out.frame(f, trails)
                if config.loiter_radius_m:
                    out.aircraft(f, config.loiter_radius_m, vehicles, st.t)
                frames += 1
                w = f.beacon_wall_ns[f.fresh & (f.beacon_wall_ns > 0)]
                if w.size:
                    shown_ms.append(float(np.median(time.time_ns() - w)) / 1e6)
            for i, age in st.newly_silent(config.command_timeout_s):
                out.agent_text(st.t, i, "WARN", f"no command for {age:.2f} s sim: the world "
                                                "steps its body with the failsafe command")
            if metrics_rows:
                out.metrics([m.t for m in metrics_rows], [m.dxm for m in metrics_rows],
                            [m.diameter for m in metrics_rows],
                            [float(m.alive) for m in metrics_rows])
                sized = [m for m in metrics_rows if m.gap is not None]
                out.contacts([m.t for m in sized], [m.gap for m in sized],
                             [float(m.contacts) for m in sized])
                for m in sized:
                    for i, j in m.contact_pairs:
                        for a, b in ((i, j), (j, i)):
                            out.agent_text(m.t, a, "WARN", f"in contact with agent {b}")
                _say_bounds(out, metrics_rows, said_bounds)
                metrics_rows.clear()
            n_alive = st.alive_count()
            if n_alive != alive_logged:
                out.alive_tokens(st.t, n_alive)
                alive_logged = n_alive
            statuses = [a.status for a in st.agents.values()
                        if a.status is not None and a.alive]
            ranges = impairment_ranges(s.impairment for s in statuses)
            if ranges and (ranges != imp_logged or now >= imp_due):
                out.impairment(st.t, ranges)       # on a change, and once a second
                imp_logged = ranges
                imp_due = now + 1.0
            n_isolated = isolated_count(statuses)
            if statuses and n_isolated != isolated_logged:
                out.isolated(st.t, n_isolated)
                isolated_logged = n_isolated
            _counters(st, out, counters_due, counters_seq, counters_nbrs, now,
                      config.counters_every_s,
                      losses)
            if now >= swarm_loss_due:
                swarm_loss_due = now + config.counters_every_s
                if (loss := losses.swarm()) is not None:
                    out.swarm_loss(st.t, loss)
            if lags_ms:
                lag_p50.append(float(np.median(lags_ms)))
                lag_p99.append(float(np.percentile(lags_ms, 99)))
                lags_ms.clear()
            frame_cpu_ms.append((time.process_time() - c0) * 1e3)
            now = time.monotonic()
            next_frame += period
            if next_frame < now:                     # a frame took longer than the period
                behind += 1
                next_frame = now + period
            if config.duration_s is not None and now - wall0 >= config.duration_s:
                stop = "duration"
            if signalled is not None and (not (world["up"] or st.alive_count()) or
                                          now - signalled[1] > _SIGNAL_GRACE_S):
                # stopped by a signal: a short grace while the swarm stops with it (rdv up
                # signals everyone at once), for the agents' final statuses and departures
                stop = signalled[0]
            if config.exit_with_world and world["seen"] and not world["up"]:
                # a short grace for the agents' final statuses and departures
                if world_gone_at is None:
                    world_gone_at = now
                if st.alive_count() == 0 or now - world_gone_at > 3.0:
                    stop = "world gone"
            if inbox.stop_reason == "parent exited":
                stop = "launcher gone"
        # the latest counters of every agent, whatever the throttle
        _counters(st, out, counters_due, counters_seq, counters_nbrs, math.inf, 0.0, losses)
        if (loss := losses.swarm()) is not None:
            out.swarm_loss(st.t, loss)
    finally:
        bus.close()
        out.close()          # flush, and close the file with its footer
    wall = time.monotonic() - wall0
    cpu = _cpu_s() - cpu0
    stats = {
        "swarm": sw, "stop": stop, "wall_s": wall, "cpu_s": cpu,
        "cpu_fraction": cpu / wall if wall > 0 else 0.0, "frames": frames,
        "messages": n_msgs, "bad_messages": bad.total, "rejected": bad.by_reason,
        "rejected_by_source": bad.by_source, "agents_seen": len(st.agents),
        "frames_behind": behind,
        # lags: per frame the median (p99) of the beacons taken since the previous frame,
        # then the median of those over frames; first/last quarter of the run likewise
        "lag_ms_p50": _med(lag_p50),
        "lag_ms_p99": _med(lag_p99),
        "lag_ms_p50_first_quarter": _med(list(lag_p50)[:len(lag_p50) // 4]),
        "lag_ms_p50_last_quarter": _med(list(lag_p50)[-(len(lag_p50) // 4):]
                                        if len(lag_p50) >= 4 else []),
        "shown_lag_ms_p50": _med(shown_ms),
        "frame_cpu_ms_p50": _med(frame_cpu_ms),
        "rrd": str(config.rrd) if config.rrd else None,
    }
    lag = "-" if stats["lag_ms_p50"] is None else f"{stats['lag_ms_p50']:.1f} ms"
    print(f"rdv monitor: stopped ({stop}): {frames} frames, {n_msgs} messages "
          f"({bad.total} bad), {len(st.agents)} agents, CPU {100 * stats['cpu_fraction']:.0f} "
          f"%, beacon lag median {lag}" + (f"; open it with: {viewer_command(config.rrd)}"
                                           if config.rrd else ""), flush=True)
    if config.stats_json is not None:
        write_json(stats, config.stats_json)
    return 0


def _med(values) -> float | None:
    return float(np.median(list(values))) if len(values) else None


def _counters(st: SwarmState, out, due: dict[int, float], seq: dict[int, int],
              neighbours: dict[int, int], now: float, every_s: float,
              losses: LossWindow) -> None:
    """Log each agent's beacon counters, the fraction it dropped since and its neighbour
    count: a new status, at most every ``every_s`` wall seconds per agent, but at once
    when its neighbour count changed (who is isolated must not wait for the next sample:
    a short run may have none) and for its final status."""
    for a in st.agents.values():
        s = a.status
        if s is None or seq.get(a.agent_id) == s.seq:
            continue
        n = None if s.final else len(s.table)
        if now < due.get(a.agent_id, 0.0) and not s.final and n == neighbours.get(a.agent_id):
            continue
        out.beacons(s.t, a.agent_id, s.received, s.dropped,
                    losses.agent(a.agent_id, s.received, s.dropped), n)
        due[a.agent_id] = now + every_s
        seq[a.agent_id] = s.seq
        if n is not None:
            neighbours[a.agent_id] = n


def _newest_valid(key: str, cls: type, payloads: list[bytes], reject, clock: ClockFollower):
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


def _say_bounds(out: Any, rows: list[Metrics], said: set[tuple[str, int]]) -> None:
    """One line on an agent's log when the world first says its body was held to the
    speed bound, or failed (left the world)."""
    for m in rows:
        for what, ids, text in (("bounded", m.bounded, "commanded beyond the world's speed "
                                 "bound: its body is held to it"),
                                ("failed", m.failed, "its body failed: it left the world "
                                 "(removed)")):
            for i in ids:
                if (what, i) not in said:
                    said.add((what, i))
                    out.agent_text(m.t, i, "WARN", text)
