"""``rdv up [SCENARIO] [--swarm NAME] [--timeout S] [--speed K] [--json PATH] ...``

The launcher: it validates the scenario (a bad one exits 2 before anything starts),
starts the local Zenoh hub, spawns the world and then one process per agent (or
``--per-process N`` agents per process) as children in their own process group,
forwards their logs with a prefix, prints progress, and stops at convergence (diameter ≤
δ held for ``hold`` sim seconds, with every expected agent present) or at ``--timeout``
(sim seconds). It exits 0 only if the swarm converged.

Teardown (convergence, timeout, Ctrl-C or SIGTERM): SIGTERM to the children's process
groups, SIGKILL to whatever is left after 3 s, so nothing outlives the launcher; the
children also exit on their own if the launcher dies (``RDV_PARENT_PID``).

The hub (``--topology``, peer mode only):

* ``star`` (the default): a ``rdv router`` child listens on the hub endpoint (``--listen``,
  else a free loopback port; it also ``--connect``s where told), and the launcher and
  every child are Zenoh clients of it. Each process has one link, and the router fans
  every beacon out in Rust: on the project's 2-core machine this is the cheaper layout
  in CPU, memory and latency (``bench/bench_runtime.py --topology star,mesh``).
* ``mesh``: the launcher's own session is the hub, a peer, and the children are peers
  that connect to it and then to each other (Zenoh's gossip), N(N − 1)/2 links: no
  process the others depend on, at the cost of one link per pair.

Agents whose scenario ``join_at`` is > 0 are started when the sim clock reaches it (in
lockstep the world holds the clock until they join, so they join at that sim time).

Fixed-wing agents (scenario kind ``fixed_wing``) each get a ``rdv uav-bridge`` vehicle
(its JSBSim or point-mass aircraft at the scenario's start pose, ``--clock world``,
``--origin`` = the scenario's geodetic origin, listening on a UDP port chosen free at
launch) and an agent process that flies it over MAVLink on that port. The world has
no body for them; their convergence is judged here from their beacons: every aircraft
within R + δ of one common centre (:func:`rdv.math.metrics.orbit_convergence`), held for
``hold`` sim seconds. They need a paced run (speed > 0): the bridges follow the world's
clock, and in lockstep that clock would not wait for them. Every MAVLink link is signed
with a fresh key per run (``--no-mavlink-signing`` turns it off), handed to the bridges
and agents in a 0600 file of a private 0700 run directory that is removed at exit, never
on a command line. Progress, summary and JSON show the aircraft's own measures, and a run
whose aircraft flew degraded says so (:mod:`rdv.deploy.aircraft`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import queue
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from scipy.optimize import linprog  # imported up front: at teardown it cost ~1.6 s under load

from rdv.comms import codec, keys, pki
from rdv.comms.config import ConfigError, field_float, field_int
from rdv.comms.identity import Identity
from rdv.comms.messages import AgentStatus, Beacon, Clock, Metrics, VehicleStatus
from rdv.comms.proc import PARENT_ENV
from rdv.comms.security import Security, resolve_security
from rdv.comms.session import (
    Bus,
    SessionOptions,
    add_session_arguments,
    check_endpoints,
    check_listen_free,
    endpoints_are_loopback,
    free_tcp_port,
    loopback_endpoint,
)
from rdv.deploy.aircraft import AircraftTracker, DegradationThresholds
from rdv.deploy.local_run import LocalRun
from rdv.scenario import Scenario, load_scenario

__all__ = ["UpConfig", "add_arguments", "config_from_args", "in_convex_hull", "main", "run"]

DEFAULT_SCENARIO = "ten"
TOPOLOGIES = ("star", "mesh")
_TEARDOWN_TERM_S = 3.0
_CLOCK_STALL_WALL_S = 60.0
_FINAL_STATUS_WAIT_S = 1.0      # wall s the teardown waits for stopped agents' last status
_METRICS, _STATUS, _CLOCK, _ALIVE, _WORLD, _STOP = range(6)
_BEACON = 6            # fixed-wing agents' beacons (their orbit criterion)
_VEHICLE = 7           # fixed-wing agents' VehicleStatus


@dataclass(frozen=True)
class UpConfig:
    scenario: Scenario
    swarm: str
    timeout_s: float
    speed: float
    json_path: Path | None = None
    local_ids: tuple[int, ...] = ()
    per_process: int = 1
    mode: str = "peer"            # the launcher's Zenoh mode: peer (it starts the hub) or
    connect: tuple[str, ...] = () # client (of a router elsewhere); the endpoints given
    listen: tuple[str, ...] = ()
    multicast: bool = True
    insecure: bool = False        # no TLS, no access control (say so first)
    pki_dir: Path | None = None   # every process's credentials (None: a fresh CA per run)
    log_level: str = "INFO"
    progress_every_wall_s: float = 2.0
    monitor: bool = True          # start `rdv monitor` (viewer with a display, else a file)
    rrd: Path | None = None       # the monitor's recording file (default rdv-<swarm>.rrd)
    topology: str = "star"        # peer mode: a router child as hub, or a mesh of peers
    mavlink_signing: bool = True  # sign every aircraft's MAVLink link (a fresh key per run)
    degraded: DegradationThresholds = field(default_factory=DegradationThresholds)

    def __post_init__(self) -> None:
        try:
            keys.check_swarm(self.swarm)
        except ValueError as err:
            raise ConfigError("--swarm", str(err)) from None
        field_float(self.timeout_s, "--timeout", min_value=0.0, min_exclusive=True)
        field_float(self.speed, "--speed", min_value=0.0)
        field_int(self.per_process, "--per-process", min_value=1)
        if self.topology not in TOPOLOGIES:
            raise ConfigError("--topology", f"must be one of {', '.join(TOPOLOGIES)}, got "
                              f"{self.topology!r}")
        unknown = set(self.local_ids) - set(self.scenario.ids)
        if unknown:
            raise ConfigError("--agents", f"ids {sorted(unknown)} are not in the scenario")
        if self.speed == 0 and self.scenario.vehicle_agents:
            raise ConfigError("--speed", "fixed_wing agents need a paced run (K > 0): their "
                              "bridges follow the world's clock, which lockstep would not "
                              "hold for them")
        if self.mode not in ("peer", "client"):
            raise ConfigError("--mode", "rdv up runs peers or clients; start a router with "
                              "`rdv router` and --connect to it")
        check_endpoints("--connect", self.connect, secure=not self.insecure)
        check_endpoints("--listen", self.listen, secure=not self.insecure)
        if self.insecure and self.pki_dir is not None:
            raise ConfigError("--insecure", "cannot be combined with --pki")
        if not self.insecure and self.topology == "mesh":
            raise ConfigError("--topology", "a mesh of peers bypasses the router's access "
                              "control; it runs only with --insecure (the star is secure)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                   help=f"scenario TOML, or a shipped scenario's name (default {DEFAULT_SCENARIO})")
    p.add_argument("--swarm", default=None, help="swarm name (default: scenario name + random)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up after S sim seconds (default: the scenario's)")
    p.add_argument("--speed", type=float, default=None, metavar="K",
                   help="sim seconds per wall second; 0: lockstep (default: the scenario's)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH",
                   help="write the summary as JSON")
    p.add_argument("--no-monitor", action="store_true",
                   help="do not start the Rerun monitor (by default it spawns a viewer when "
                        "there is a display, else records to a file)")
    p.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="the monitor records to FILE.rrd (default without a display: "
                        "rdv-<swarm>.rrd)")
    p.add_argument("--agents", default=None, metavar="IDS",
                   help="start only these scenario agents here (e.g. 0-4; others run "
                        "elsewhere with `rdv agent`)")
    p.add_argument("--per-process", type=int, default=1, metavar="N",
                   help="agents per agent process (default 1: one process per agent)")
    p.add_argument("--topology", choices=TOPOLOGIES, default="star",
                   help="peer mode: star, every process a client of a router child (the "
                        "default), or mesh, every process a peer linked to every other")
    p.add_argument("--no-mavlink-signing", action="store_true",
                   help="aircraft: run the MAVLink links unsigned (by default each run signs "
                        "them with a fresh key)")
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="log level of the children")
    add_session_arguments(p)


def config_from_args(args: argparse.Namespace) -> UpConfig:
    scn = load_scenario(args.scenario)
    try:
        local = keys.parse_ids(args.agents) if args.agents else scn.ids
    except ValueError as err:
        raise ConfigError("--agents", str(err)) from None
    swarm = args.swarm or f"{_chunk(scn.name)}-{secrets.token_hex(3)}"
    if args.cert is not None or args.key is not None or args.ca is not None:
        raise ConfigError("--cert", "rdv up starts processes of several identities: give "
                          "--pki DIR (see rdv pki), or nothing for a fresh CA per run")
    return UpConfig(scenario=scn, swarm=swarm,
                    timeout_s=scn.convergence.timeout_s if args.timeout is None else args.timeout,
                    speed=scn.world.speed if args.speed is None else args.speed,
                    json_path=args.json,
                    local_ids=tuple(local), per_process=args.per_process,
                    mode=args.mode or "peer", connect=tuple(args.connect),
                    listen=tuple(args.listen), multicast=not args.no_multicast,
                    insecure=args.insecure, pki_dir=args.pki,
                    log_level=args.log_level,
                    monitor=not args.no_monitor, rrd=args.rrd, topology=args.topology,
                    mavlink_signing=not args.no_mavlink_signing)


def agent_process_groups(scn: Scenario, local_ids: tuple[int, ...], per_process: int
                         ) -> list[tuple[float, tuple[int, ...]]]:
    """(join time, agent ids) of each agent process rdv up starts: the ground agents that
    join at one time, ``per_process`` to a process in id order; each aircraft alone."""
    agents = sorted((a for a in scn.agents if a.agent_id in local_ids),
                    key=lambda a: (a.join_at_s, a.agent_id))
    out: list[tuple[float, tuple[int, ...]]] = []
    for a in agents:
        if a.agent_id in scn.vehicle_ids:
            out.append((a.join_at_s, (a.agent_id,)))
    ground = [a for a in agents if a.agent_id not in scn.vehicle_ids]
    for t in sorted({a.join_at_s for a in ground}):
        batch = [a.agent_id for a in ground if a.join_at_s == t]
        out += [(t, tuple(batch[k:k + per_process])) for k in range(0, len(batch), per_process)]
    return out


def _chunk(name: str) -> str:
    out = "".join(c if c.isalnum() or c in "_-." else "-" for c in name).strip("-.")
    return out[:40] or "swarm"


def main(args: argparse.Namespace) -> int:
    return run(config_from_args(args))


# --------------------------------------------------------------------------- children


@dataclass
class _Child:
    name: str
    ids: tuple[int, ...]
    proc: subprocess.Popen
    pgid: int
    reader: threading.Thread | None = None


class _Children:
    """The launcher's child processes, in one process group where possible."""

    def __init__(self, log_q: queue.SimpleQueue) -> None:
        self.children: list[_Child] = []
        self.log_q = log_q
        self.pgid: int | None = None

    def spawn(self, name: str, argv: list[str], ids: tuple[int, ...] = ()) -> _Child:
        env = dict(os.environ, PYTHONUNBUFFERED="1", **{PARENT_ENV: str(os.getpid())})
        kwargs: dict[str, Any] = dict(stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1, env=env,
                                      errors="replace")
        proc = None
        if self.pgid is not None:
            try:
                proc = subprocess.Popen(argv, process_group=self.pgid, **kwargs)
            except (PermissionError, OSError):
                proc = None                         # the group is gone: start a new one
        if proc is None:
            proc = subprocess.Popen(argv, process_group=0, **kwargs)
            if self.pgid is None:
                self.pgid = proc.pid
        child = _Child(name, ids, proc, os.getpgid(proc.pid) if proc.poll() is None
                       else proc.pid)
        child.reader = threading.Thread(target=self._forward, args=(child,), daemon=True)
        child.reader.start()
        self.children.append(child)
        return child

    def _forward(self, child: _Child) -> None:
        stream: TextIO | None = child.proc.stdout
        if stream is None:
            return
        for line in stream:
            self.log_q.put(f"[{child.name}] {line.rstrip()}")

    def running(self) -> list[_Child]:
        return [c for c in self.children if c.proc.poll() is None]

    def exited(self) -> str:
        """Why the group is gone ("the router exited (status 2)") if every child it
        started has exited, else "" (also when it started none)."""
        if not self.children or self.running():
            return ""
        c = self.children[0]
        return f"the {c.name} exited (status {c.proc.returncode})"

    def running_ids(self) -> set[int]:
        return {i for c in self.running() for i in c.ids}

    def pgids(self) -> set[int]:
        return {c.pgid for c in self.children}

    def signal_all(self, sig: int) -> None:
        for pg in self.pgids():
            try:
                os.killpg(pg, sig)
            except (ProcessLookupError, PermissionError):
                pass
        for c in self.running():      # in case one is not in a group we know
            try:
                c.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def teardown(self, wait_hook: Any = None) -> None:
        """SIGTERM everything, wait up to 3 s, then SIGKILL what is left; reap all."""
        self.signal_all(signal.SIGTERM)
        deadline = time.monotonic() + _TEARDOWN_TERM_S
        while self.running() and time.monotonic() < deadline:
            if wait_hook is not None:
                wait_hook(0.05)
            else:
                time.sleep(0.05)   # polling for exit, bounded by the deadline
        if self.running():
            self.signal_all(signal.SIGKILL)
        for c in self.children:
            try:
                c.proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass
        # Group members we did not spawn directly (none expected) still get a SIGKILL.
        for pg in self.pgids():
            try:
                os.killpg(pg, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for c in self.children:
            if c.reader is not None:
                c.reader.join(timeout=1.0)


# --------------------------------------------------------------------------- the run


@dataclass
class _State:
    metrics: Metrics | None = None
    clock: Clock | None = None
    statuses: dict[int, AgentStatus] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    ever_alive: set[int] = field(default_factory=set)
    world_up: bool = False
    below_since: float | None = None
    travelled: dict[int, float] = field(default_factory=dict)
    positions: dict[int, tuple[float, ...]] = field(default_factory=dict)
    stop: str | None = None
    bad: int = 0
    frozen: bool = False      # after the stop decision: keep metrics/clock as they were
    clock_started_wall: float | None = None    # when the sim clock first moved
    stopped_wall: float | None = None
    beacons: dict[int, Beacon] = field(default_factory=dict)   # fixed-wing agents' latest
    orbit: Any = None                          # rdv.math.metrics.OrbitCheck, latest
    orbit_below_since: float | None = None
    orbit_t: float = 0.0                       # the oldest of the aircraft's latest beacons
    orbit_radii_range: tuple[float, float] | None = None   # over the current hold
    aircraft: AircraftTracker | None = None


@dataclass(frozen=True)
class _Credentials:
    """The run's security: the launcher's own (None: --insecure), the directory the
    children take theirs from, and the local run that owns it (None with --pki)."""

    security: Security | None
    pki_dir: Path | None
    local: LocalRun | None


@contextlib.contextmanager
def _credentials(config: UpConfig, groups: list[tuple[int, ...]]) -> Iterator[_Credentials]:
    if config.insecure:
        yield _Credentials(None, None, None)
    elif config.pki_dir is not None:
        sec = resolve_security(swarm=config.swarm, identity=Identity(config.swarm, "monitor"),
                               insecure=False, pki_dir=config.pki_dir, cert=None, key=None,
                               ca=None, reader=True)
        for ident in (Identity(config.swarm, "world"),
                      *(Identity.agent(config.swarm, *g) for g in groups)):
            pki.load_credentials(config.pki_dir, ident)     # a missing one: say so now
        yield _Credentials(sec, config.pki_dir, None)
    else:
        with LocalRun(config.swarm, groups) as local:
            yield _Credentials(local.security(), local.dir, local)


def run(config: UpConfig) -> int:
    log_q: queue.SimpleQueue = queue.SimpleQueue()
    monitor = _Children(log_q)       # the monitor: stopped after the others, so it records
    hub_router = _Children(log_q)    # the star's router: stopped last, it carries the others
    plan = agent_process_groups(config.scenario, config.local_ids, config.per_process)
    with _credentials(config, [ids for _, ids in plan]) as creds:
        try:
            return _run(config, log_q, monitor, hub_router, plan, creds)
        finally:                     # whatever escaped _run: nothing outlives the launcher
            monitor.teardown()
            hub_router.teardown()


def _run(config: UpConfig, log_q: queue.SimpleQueue, monitor: _Children,
         hub_router: _Children, plan: list[tuple[float, tuple[int, ...]]],
         creds: _Credentials) -> int:
    scn = config.scenario
    out = sys.stdout
    tty = out.isatty()
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    children = _Children(log_q)
    st = _State()
    stop_requested = threading.Event()
    security = creds.security
    proto = "tcp" if security is None else "tls"
    if security is None:
        _say(out, tty, "rdv up: INSECURE (--insecure): no TLS, no authentication, no access "
             "control; anyone who reaches the network can join or steer this swarm")

    def on_signal(signum: int, frame: object) -> None:
        stop_requested.set()
        inbox.put((_STOP, signal.Signals(signum).name, b""))

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    hub = None
    hub_eps: tuple[str, ...] = ()
    if config.mode == "peer":
        hub_eps = config.listen or (loopback_endpoint(free_tcp_port(), proto),)
        hub = hub_eps[0]
        if config.topology == "star":
            own = SessionOptions(mode="client", connect=hub_eps, multicast=False,
                                 security=security)
            child_opts = own
        else:
            own = SessionOptions(mode="peer", connect=config.connect, listen=hub_eps,
                                 multicast=config.multicast, security=security)
            local_only = endpoints_are_loopback([*hub_eps, *config.connect])
            child_opts = SessionOptions(mode="peer", connect=(*hub_eps, *config.connect),
                                        listen=(f"{proto}/127.0.0.1:0",) if local_only else
                                        (f"{proto}/0.0.0.0:0",), multicast=config.multicast,
                                        security=security)
    else:
        own = SessionOptions(mode="client", connect=config.connect, multicast=config.multicast,
                             security=security)
        child_opts = own
    t_wall0 = time.monotonic()
    reason = "interrupted"
    bus = None
    rrd = None
    base = [sys.executable, "-m", "rdv"]
    scenario_path = str(Path(scn.source).resolve())
    run_dir: Path | None = None
    if scn.vehicle_ids:
        st.aircraft = AircraftTracker(scn.vehicle_ids)
    try:
        if config.mode == "peer":
            check_listen_free(hub_eps)
        if config.mode == "peer" and config.topology == "star":
            router_args = [*base, "router", "--listen", *hub_eps]
            if config.connect:
                router_args += ["--connect", *config.connect]
            if not config.multicast:
                router_args.append("--no-multicast")
            if security is None:
                router_args.append("--insecure")
            else:
                router_args += ["--swarm", config.swarm, "--scenario", scenario_path,
                                "--pki", str(creds.pki_dir), "--log-level", config.log_level]
                router_args += [a for _, ids in plan if len(ids) > 1
                                for a in ("--agent-group", keys.format_ids(ids))]
            bus = _open_via_router(own, hub_router.spawn("router", router_args), stop_requested)
        else:
            try:
                bus = Bus(own)
            except ConnectionError as err:
                raise ConfigError("--connect" if own.mode == "client" else "--listen",
                                  str(err)) from None
        put = inbox.put
        sw = config.swarm
        bus.subscribe(keys.metrics(sw), lambda k, p: put((_METRICS, k, p)))
        bus.subscribe(keys.statuses_all(sw), lambda k, p: put((_STATUS, k, p)))
        bus.subscribe(keys.clock(sw), lambda k, p: put((_CLOCK, k, p)))
        bus.subscribe_liveliness(keys.alive_all(sw), lambda k, a: put((_ALIVE, k, a)))
        bus.subscribe_liveliness(keys.world_alive(sw), lambda k, a: put((_WORLD, k, a)))
        vehicle_ids = scn.vehicle_ids
        key_file: Path | None = None
        if vehicle_ids:
            bus.subscribe(keys.beacons_all(sw), lambda k, p: put((_BEACON, k, p)))
            bus.subscribe(keys.vehicles_all(sw), lambda k, p: put((_VEHICLE, k, p)))
            run_dir = Path(tempfile.mkdtemp(prefix=f"rdv-{sw}-"))    # 0700, ours
            if config.mavlink_signing:
                from rdv.mavlink.io import write_signing_key_file

                key_file = run_dir / "mavlink.key"
                write_signing_key_file(key_file, secrets.token_bytes(32))
        if creds.local is not None and hub is not None:
            creds.local.record_hub(hub_eps)       # local tools find the run by its name
        _say(out, tty, f"rdv up: scenario {scn.name!r} ({len(scn.agents)} agents, "
             f"{len(config.local_ids)} here), swarm {sw!r}, speed "
             f"{'lockstep' if config.speed == 0 else f'{config.speed:g}x'}, timeout "
             f"{config.timeout_s:g} s" + (f", hub {hub} ({config.topology})" if hub else "")
             + (", mutual TLS and access control" if security is not None else ""))
        zargs = child_opts.to_args(creds.pki_dir)
        rrd = _start_monitor(config, monitor, log_q, out, tty, base, scenario_path, zargs)
        world = children.spawn("world", [*base, "world", "--swarm", sw, "--scenario",
                                         scenario_path, "--speed", repr(config.speed),
                                         "--log-level", config.log_level, *zargs])
        deadline = time.monotonic() + 60.0
        while not st.world_up and st.stop is None:
            _pump(inbox, st, scn, 0.1)
            _print_logs(log_q, out, tty)
            if world.proc.poll() is not None:
                raise RuntimeError(f"the world exited with status {world.proc.returncode}")
            if gone := hub_router.exited():
                raise RuntimeError(gone)
            if time.monotonic() > deadline:
                raise RuntimeError("the world did not come up within 60 s")
        def spawn_agents(groups: list[tuple[int, ...]]) -> None:
            for ids in groups:
                if ids[0] in vehicle_ids:
                    a = scn.agent(ids[0])
                    assert run_dir is not None
                    signing = [] if key_file is None else ["--signing-key-file", str(key_file)]
                    url = _spawn_vehicle(children, base, sw, scn, a, zargs, run_dir, signing)
                    children.spawn(f"agent {a.agent_id}",
                                   [*base, "agent", "--swarm", sw, "--scenario", scenario_path,
                                    "--id", str(a.agent_id), "--mavlink", url, *signing,
                                    "--log-level", config.log_level, *zargs], ids)
                    continue
                idtext = keys.format_ids(ids)
                name = f"agent {idtext}" if len(ids) <= 3 else f"agents {ids[0]}..{ids[-1]}"
                children.spawn(name, [*base, "agent", "--swarm", sw, "--scenario", scenario_path,
                                      "--ids", idtext, "--log-level", config.log_level, *zargs],
                               ids)

        spawn_agents([ids for t0, ids in plan if t0 <= 0.0])
        pending = [(t0, ids) for t0, ids in plan if t0 > 0.0]
        remote = set(scn.ids) - set(config.local_ids)
        last_progress = 0.0
        last_t, last_t_wall = -1.0, time.monotonic()
        reason = "timeout"
        while st.stop is None:
            _pump(inbox, st, scn, 0.1)
            _print_logs(log_q, out, tty)
            t = st.clock.t if st.clock is not None else 0.0
            now = time.monotonic()
            if t > last_t:
                last_t, last_t_wall = t, now
            elif now - last_t_wall > _CLOCK_STALL_WALL_S:
                reason = f"the sim clock stalled for {_CLOCK_STALL_WALL_S:g} s (wall)"
                break
            due = [ids for t0, ids in pending if t0 <= t + 1e-9]
            if due:
                spawn_agents(due)
                pending = [(t0, ids) for t0, ids in pending if ids not in due]
            if world.proc.poll() is not None:
                reason = f"the world exited (status {world.proc.returncode})"
                break
            if gone := hub_router.exited():
                reason = gone
                break
            expected = children.running_ids() | (remote & st.alive)
            m = st.metrics
            if vehicle_ids:
                # Every scenario aircraft must be flying (a dead one is not "converged").
                flying = expected & vehicle_ids
                _check_orbits(st, scn, flying if flying == vehicle_ids else set())
                expected -= vehicle_ids
            # Held in the aircraft's own time (their beacons'), which lags the world's
            # clock when a bridge cannot keep up with the speed.
            orbits_ok = not vehicle_ids or (st.orbit_below_since is not None and (
                st.orbit_t - st.orbit_below_since >= scn.convergence.hold_s - 1e-9))
            if not expected and vehicle_ids:           # aircraft only
                if orbits_ok and not pending and remote <= st.ever_alive:
                    st.below_since = st.orbit_below_since
                    reason = "converged"
                    break
            elif m is not None and not pending and remote <= st.ever_alive and expected and \
                    expected <= set(m.ids) and m.diameter <= scn.convergence.delta_m:
                if st.below_since is None:
                    st.below_since = m.t
                if m.t - st.below_since >= scn.convergence.hold_s - 1e-9 and orbits_ok:
                    reason = "converged"
                    break
            elif m is not None:
                st.below_since = None
            if t >= config.timeout_s:
                reason = "timeout"
                break
            if now - last_progress >= (0.25 if tty else config.progress_every_wall_s):
                last_progress = now
                _progress(out, tty, st, len(expected), aircraft_only=not expected and
                          bool(vehicle_ids))
        if st.stop is not None:
            reason = f"interrupted ({st.stop})"
    except RuntimeError as err:
        reason = str(err)
    finally:
        st.frozen = True
        st.stopped_wall = time.monotonic()
        hook = (lambda dt: _pump(inbox, st, scn, dt)) if bus is not None else None
        monitor.signal_all(signal.SIGTERM)   # it records the others' ends, then exits
        stopping = children.running_ids()
        children.teardown(wait_hook=hook)
        # Only agents that stopped cleanly sent a final status, and only a live router
        # can still carry one.
        stopping &= {i for c in children.children if c.proc.returncode == 0 for i in c.ids}
        if hub_router.exited():
            stopping = set()
        if bus is not None:
            # The final statuses: an agent's last one may still be on its way (through
            # the router, in a star) when its process has exited.
            deadline = time.monotonic() + _FINAL_STATUS_WAIT_S
            while time.monotonic() < deadline and not all(
                    i in st.statuses and st.statuses[i].final for i in stopping):
                _pump(inbox, st, scn, 0.05)
            _pump(inbox, st, scn, 0.0, budget_s=1.0)
        _print_logs(log_q, out, tty)
        if bus is not None:
            bus.close()
        for s, h in old.items():
            signal.signal(s, h)
        if run_dir is not None:
            if st.aircraft is not None:
                st.aircraft.bridge_stats = _bridge_stats(run_dir)
            shutil.rmtree(run_dir, ignore_errors=True)     # the key goes with it
    try:
        summary = _summary(config, st, reason, time.monotonic() - t_wall0, children)
        _say(out, tty, _human(summary))
    finally:
        monitor.teardown()          # it has been closing its file meanwhile
        hub_router.teardown()
        _print_logs(log_q, out, tty)
    if rrd is not None:
        _say(out, tty, f"rdv up: the monitor's recording is {rrd}; open it with: rerun {rrd}")
    if config.json_path is not None:
        config.json_path.parent.mkdir(parents=True, exist_ok=True)
        config.json_path.write_text(json.dumps(summary, indent=2) + "\n")
    if reason.startswith("interrupted"):
        return 130
    return 0 if summary["converged"] else 1


def _open_via_router(opts: SessionOptions, router: _Child, stop: threading.Event,
                     timeout_s: float = 30.0) -> Bus:
    """The launcher's client session to the star's router, which is still starting."""
    deadline = time.monotonic() + timeout_s
    while True:
        if stop.is_set():
            raise RuntimeError("interrupted (before the hub router was reachable)")
        if router.proc.poll() is not None:
            raise RuntimeError(f"the hub router exited (status {router.proc.returncode}); "
                               f"is {', '.join(opts.connect)} free?")
        try:
            return Bus(opts, open_timeout_s=min(2.0, max(0.1, deadline - time.monotonic())))
        except ConnectionError:
            if time.monotonic() >= deadline:
                raise RuntimeError(f"cannot reach the hub router at {', '.join(opts.connect)} "
                                   f"within {timeout_s:g} s") from None


def has_display() -> bool:
    """Whether a local viewer window can open (X11/Wayland on Linux; macOS, Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _start_monitor(config: UpConfig, children: _Children, log_q: queue.SimpleQueue,
                   out: TextIO, tty: bool, base: list[str], scenario_path: str,
                   zargs: list[str]) -> Path | None:
    """Spawn `rdv monitor` (before the world, so it sees the run from t = 0) and wait for
    its subscriptions (its "watching swarm" line, 30 s at most). Returns its file.

    ``children`` holds the monitor alone, in its own process group: it is signalled with
    the others and waits (1.5 s at most) for the world and the agents to go, so it records
    their final statuses, then closes its file; it is reaped after the summary."""
    if not config.monitor:
        return None
    rrd = config.rrd
    sink = ["--spawn"] if has_display() else []      # and the file too, if --rrd
    if rrd is None and not sink:
        rrd = Path(f"rdv-{config.swarm}.rrd")
    if rrd is not None:
        sink += ["--rrd", str(rrd)]
    mon = children.spawn("monitor", [*base, "monitor", "--swarm", config.swarm, "--scenario",
                                     scenario_path, *sink, "--log-level", config.log_level,
                                     *zargs])
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and mon.proc.poll() is None:
        try:
            line = log_q.get(timeout=0.1)
        except queue.Empty:
            continue
        _say(out, tty, line)
        if line.startswith("[monitor]") and "watching swarm" in line:
            break
    else:
        _say(out, tty, "rdv up: the monitor is not ready (or exited); going on without "
             "waiting for it")
    return rrd


def _pump(inbox: queue.SimpleQueue, st: _State, scn: Scenario, timeout: float,
          budget_s: float = 0.25) -> None:
    """Apply what has arrived: wait up to ``timeout`` for the first item, then drain for
    at most ``budget_s`` wall seconds (a backlog is left for the next call, so neither
    the progress loop nor the teardown's deadline waits on it)."""
    try:
        item = inbox.get(timeout=timeout) if timeout > 0 else inbox.get_nowait()
    except queue.Empty:
        return
    stop_at = time.monotonic() + budget_s
    while True:
        kind, key, payload = item
        try:
            if st.frozen and kind in (_METRICS, _CLOCK, _ALIVE):
                pass
            elif kind == _METRICS:
                m = codec.decode(payload, Metrics)
                if st.metrics is None or m.t >= st.metrics.t:
                    st.metrics = m
                    for i, d, pos in zip(m.ids, m.travelled, m.positions, strict=True):
                        st.travelled[i] = d
                        st.positions[i] = pos
            elif kind == _STATUS:
                s = codec.decode(payload, AgentStatus)
                held = st.statuses.get(s.src)
                if held is None or (s.t, s.seq) >= (held.t, held.seq) or s.final:
                    st.statuses[s.src] = s
            elif kind == _CLOCK:
                c = codec.decode(payload, Clock)
                if st.clock is None or c.t >= st.clock.t:
                    st.clock = c
                if c.t > 0.0 and st.clock_started_wall is None:
                    st.clock_started_wall = time.monotonic()
                if st.aircraft is not None:
                    st.aircraft.on_clock(st.clock.t)
            elif kind == _ALIVE:
                i = keys.agent_id_from_key(key)
                if i is not None:
                    if payload:
                        st.alive.add(i)
                        st.ever_alive.add(i)
                    else:
                        st.alive.discard(i)
            elif kind == _WORLD:
                st.world_up = bool(payload)
            elif kind == _BEACON:
                if not st.frozen:
                    b = codec.decode(payload, Beacon)
                    if not _usable_aircraft_beacon(b, key, st, scn):
                        st.bad += 1
                    else:
                        if (held := st.beacons.get(b.src)) is None or b.t >= held.t:
                            st.beacons[b.src] = b
                        if st.aircraft is not None:
                            st.aircraft.on_beacon(b, st.clock.t if st.clock else None)
            elif kind == _VEHICLE:
                v = codec.decode(payload, VehicleStatus)
                if st.aircraft is not None and keys.agent_id_from_key(key) == v.src:
                    st.aircraft.on_status(v)
            elif kind == _STOP:
                st.stop = key
        except codec.DecodeError:
            st.bad += 1
        if time.monotonic() >= stop_at:
            return
        try:
            item = inbox.get_nowait()
        except queue.Empty:
            return


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (the bridge binds it next)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def vehicle_bridge_args(swarm: str, scn: Scenario, a: Any, port: int) -> list[str]:
    """``rdv uav-bridge`` arguments for fixed-wing agent ``a``: its scenario pose (ENU at
    the geodetic origin; heading ENU, counter-clockwise from east) as the bridge's
    geodetic start (lat/lon in degrees, altitude MSL, heading clockwise from north)."""
    from rdv.math.geodesy import ned_to_geodetic

    origin = scn.geodetic_origin
    x, y, z = a.pose.position
    lat, lon, alt = ned_to_geodetic(y, x, -z, origin)
    psi = a.pose.heading if a.pose.heading is not None else 0.0
    v = a.vehicle
    return [
        "uav-bridge", "--swarm", swarm, "--id", str(a.agent_id),
        "--aircraft", v.aircraft, "--backend", v.backend,
        "--mavlink", f"udpin:127.0.0.1:{port}",
        "--lat", repr(math.degrees(lat)), "--lon", repr(math.degrees(lon)),
        "--alt-m", repr(alt), "--heading-deg", repr(math.degrees(math.pi / 2 - psi)),
        "--airspeed-mps", repr(v.airspeed_mps), "--clock", "world",
        "--origin", f"{math.degrees(origin.lat_rad)!r},{math.degrees(origin.lon_rad)!r},"
                    f"{origin.alt_m!r}"]


def _spawn_vehicle(children: _Children, base: list[str], swarm: str, scn: Scenario, a: Any,
                   zargs: list[str], run_dir: Path, signing: list[str]) -> str:
    """Start the bridge of fixed-wing agent ``a`` (its stats JSON in ``run_dir``); returns
    the URL its agent connects to."""
    port = free_udp_port()
    children.spawn(f"bridge {a.agent_id}",
                   [*base, *vehicle_bridge_args(swarm, scn, a, port), *signing,
                    "--stats-json", str(run_dir / f"bridge-{a.agent_id}.json"), *zargs])
    return f"udpout:127.0.0.1:{port}"


def _bridge_stats(run_dir: Path) -> dict[int, dict[str, Any]]:
    """The bridges' ``--stats-json`` files, by system id (a bridge killed before it wrote
    one has none)."""
    out: dict[int, dict[str, Any]] = {}
    for path in run_dir.glob("bridge-*.json"):
        try:
            doc = json.loads(path.read_text())
            out[int(doc["system_id"])] = doc
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return out


_BEACON_FUTURE_S = 30.0    # as the fixed-wing agents: vehicle clocks may run a little apart


def _usable_aircraft_beacon(b: Beacon, key: str, st: _State, scn: Scenario) -> bool:
    """A beacon the orbit criterion may use: from one of the scenario's aircraft, on its
    own key, in the scenario's dimension, and not stamped absurdly far ahead of the
    world's clock (one such beacon would otherwise pin that aircraft's entry)."""
    return (b.src in scn.vehicle_ids and keys.agent_id_from_key(key) == b.src
            and len(b.position) == scn.dim
            and (st.clock is None or b.t <= st.clock.t + _BEACON_FUTURE_S))


def _check_orbits(st: _State, scn: Scenario, expected: set[int]) -> None:
    """Update the orbit criterion from the fixed-wing agents' latest beacons."""
    from rdv.math.metrics import orbit_convergence

    if not expected or not expected <= set(st.beacons):
        st.orbit_below_since = None
        return
    bs = [st.beacons[i] for i in sorted(expected)]
    check = orbit_convergence(np.array([b.position for b in bs]), scn.loiter_radius_m or 0.0,
                              scn.convergence.delta_m)
    st.orbit = check
    t = st.orbit_t = min(b.t for b in bs)
    if check.converged:
        radii = _orbit_radii(st, scn).get("radii_m", [])
        if st.orbit_below_since is None:
            st.orbit_below_since = t
            st.orbit_radii_range = (min(radii), max(radii)) if radii else None
        elif radii and st.orbit_radii_range is not None:
            lo, hi = st.orbit_radii_range
            st.orbit_radii_range = (min(lo, *radii), max(hi, *radii))
    else:
        st.orbit_below_since = None


def _orbit_radii(st: _State, scn: Scenario) -> dict[str, Any]:
    """How the aircraft orbit, from their last beacons: each one's orbit centre
    (rdv.math.control.orbit_centres), their spread, and each aircraft's distance from the
    mean orbit centre (≈ R when they orbit one point)."""
    from rdv.math.control import orbit_centres

    if not st.beacons:
        return {}
    bs = [st.beacons[i] for i in sorted(st.beacons)]
    P = np.array([b.position for b in bs])
    O = orbit_centres(P, np.array([b.velocity for b in bs]), scn.loiter_radius_m or 0.0)
    c = O[:, :2].mean(axis=0)
    return {"orbit_centres_spread_m": float(np.ptp(O[:, :2], axis=0).max()),
            "radii_m": [float(r) for r in np.linalg.norm(P[:, :2] - c, axis=1)],
            "altitudes_m": [float(z) for z in P[:, 2]]}


def _say(out: TextIO, tty: bool, text: str) -> None:
    if tty:
        out.write("\r\033[K")
    out.write(text + "\n")
    out.flush()


def _print_logs(log_q: queue.SimpleQueue, out: TextIO, tty: bool) -> None:
    lines = []
    while True:
        try:
            lines.append(log_q.get_nowait())
        except queue.Empty:
            break
    if lines:
        _say(out, tty, "\n".join(lines))


def _totals(st: _State) -> dict[str, int]:
    tot = {"sent": 0, "received": 0, "dropped": 0, "rejected": 0, "missed_beacons": 0,
           "missed_odometry": 0}
    for s in st.statuses.values():
        tot["sent"] += s.sent
        tot["received"] += s.received
        tot["dropped"] += s.dropped
        tot["rejected"] += s.rejected
        tot["missed_beacons"] += s.missed_beacons
        tot["missed_odometry"] += s.missed_odometry
    return tot


def _progress(out: TextIO, tty: bool, st: _State, expected: int, *,
              aircraft_only: bool = False) -> None:
    m = st.metrics
    tot = _totals(st)
    lossp = 100.0 * tot["dropped"] / tot["received"] if tot["received"] else 0.0
    rate = f"{st.clock.rate:.1f}x" if st.clock is not None else "-"
    if aircraft_only and st.aircraft is not None:
        t = st.clock.t if st.clock else 0.0
        line = (f"  t = {t:7.2f} s ({rate})  {st.aircraft.progress(st.orbit)}  beacons rx "
                f"{tot['received']} dropped {tot['dropped']} ({lossp:.0f} %)")
    elif m is None:
        line = f"  t = {st.clock.t if st.clock else 0.0:7.2f} s  waiting for metrics..."
    else:
        line = (f"  t = {m.t:7.2f} s ({rate})  alive {m.alive}/{expected}  diameter "
                f"{m.diameter:8.3f} m  d_xm {m.dxm:7.3f} m  beacons rx {tot['received']} "
                f"dropped {tot['dropped']} ({lossp:.0f} %)")
    if tty:
        out.write("\r\033[K" + line)
    else:
        out.write(line + "\n")
    out.flush()


def in_convex_hull(point: np.ndarray, points: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``point`` (M,) lies in the convex hull of ``points`` (N, M) (within tol)."""
    P = np.asarray(points, dtype=np.float64)
    x = np.asarray(point, dtype=np.float64)
    n = P.shape[0]
    if n == 0:
        return False
    # Feasibility: λ ≥ 0, Σλ = 1, Pᵀλ = x  (works in any dimension, degenerate sets too).
    A_eq = np.vstack([P.T, np.ones((1, n))])
    b_eq = np.concatenate([x, [1.0]])
    res = linprog(np.zeros(n), A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * n, method="highs")
    if res.status == 0:
        return True
    # Allow points within tol of the hull (numerical slack on the boundary).
    dist = np.min(np.linalg.norm(P - x, axis=1))
    return bool(dist <= tol)


def _summary(config: UpConfig, st: _State, reason: str, wall_s: float,
             children: _Children) -> dict[str, Any]:
    scn = config.scenario
    m = st.metrics
    converged = reason == "converged"
    agents: dict[str, Any] = {}
    exit_codes: dict[int, int | None] = {}
    for c in children.children:
        for i in c.ids:
            exit_codes[i] = c.proc.returncode
    final_ids = list(m.ids) if m is not None else []
    air = st.aircraft.summary(config.degraded) if st.aircraft is not None else None
    flown = air["aircraft"] if air is not None else {}
    for a in scn.agents:
        i = a.agent_id
        s = st.statuses.get(i)
        own = flown.get(str(i))        # an aircraft: its measures are its beacons'
        agents[str(i)] = {
            "present_at_end": (i in final_ids if own is None
                               else own["final_position"] is not None),
            "travelled_m": st.travelled.get(i) if own is None else own["travelled_m"],
            "initial_position": list(a.pose.position),
            "final_position": (list(st.positions[i]) if i in st.positions else None)
            if own is None else own["final_position"],
            "sent": s.sent if s else 0,
            "received": s.received if s else 0,
            "dropped": s.dropped if s else 0,
            "dropped_loss": s.dropped_loss if s else 0,
            "dropped_range": s.dropped_range if s else 0,
            "rejected": s.rejected if s else 0,
            "missed_beacons": s.missed_beacons if s else 0,
            "missed_odometry": s.missed_odometry if s else 0,
            "final_status": bool(s.final) if s else False,
            "exit_code": exit_codes.get(i),
        }
    meeting = None
    in_hull = None
    if m is not None and m.positions:
        P = np.asarray(m.positions)
        meeting = P.mean(axis=0).tolist()
        took_part = [a for a in scn.agents if a.agent_id in st.travelled]
        init = np.asarray([a.pose.position for a in took_part]) if took_part else P
        in_hull = in_convex_hull(np.asarray(meeting), init, tol=1e-6)
    tot = _totals(st)
    return {
        "scenario": scn.name,
        "source": scn.source,
        "swarm": config.swarm,
        "converged": converged,
        "reason": reason,
        "time_s": st.clock.t if st.clock is not None else 0.0,
        "Tc_s": st.below_since if converged else None,
        "wall_s": wall_s,
        "run_wall_s": (st.stopped_wall - st.clock_started_wall
                       if st.stopped_wall is not None and st.clock_started_wall is not None
                       else None),
        "speed": config.speed,
        "delta_m": scn.convergence.delta_m,
        "hold_s": scn.convergence.hold_s,
        "alive": (m.alive if m is not None else 0) + (air["flying"] if air else 0),
        "diameter_m": m.diameter if m is not None else None,
        "dxm_m": m.dxm if m is not None else None,
        "meeting_point": meeting,
        "meeting_point_in_initial_hull": in_hull,
        "orbit": None if st.orbit is None else {
            "converged": bool(st.orbit.converged), "centre_m": list(st.orbit.centre_m),
            "spread_m": st.orbit.spread_m, "limit_m": st.orbit.limit_m,
            "distances_m": list(st.orbit.distances_m),
            "loiter_radius_m": scn.loiter_radius_m,
            "ids": sorted(st.beacons), **_orbit_radii(st, scn),
            "radii_range_in_hold_m": (None if st.orbit_radii_range is None
                                      else list(st.orbit_radii_range))},
        "agents": agents,
        "aircraft": air,
        "degraded": air["degraded"] if air is not None else [],
        "totals": {**tot, "loss_fraction": (tot["dropped"] / tot["received"]
                                            if tot["received"] else 0.0)},
        "rejected_messages": st.bad,
    }


def _human(s: dict[str, Any]) -> str:
    tc = f", Tc = {s['Tc_s']:.2f} s" if s["Tc_s"] is not None else ""
    mp = s["meeting_point"]
    mp_text = "-" if mp is None else "[" + ", ".join(f"{x:.3f}" for x in mp) + "]"
    tot = s["totals"]
    dm = s["diameter_m"]
    degraded = s.get("degraded") or []
    verdict = "CONVERGED" if s["converged"] else "NOT CONVERGED"
    if degraded:
        verdict += " but DEGRADED"
    air = s.get("aircraft")
    aircraft_only = air is not None and air["flying"] == s["alive"]
    lines = [
        f"rdv up: {verdict} ({s['reason']}) at "
        f"t = {s['time_s']:.2f} s sim{tc}, {s['wall_s']:.1f} s wall",
        *[f"  degraded: {why}" for why in degraded],
        *([] if aircraft_only else [
            f"  {s['alive']} agents, diameter {'-' if dm is None else f'{dm:.4f}'} m "
            f"(δ = {s['delta_m']:g}), meeting point {mp_text}"
            + ("" if s["meeting_point_in_initial_hull"] is None else
               f" ({'inside' if s['meeting_point_in_initial_hull'] else 'OUTSIDE'} the "
               "initial hull)")]),
        f"  beacons sent {tot['sent']}, received {tot['received']}, dropped {tot['dropped']} "
        f"({100 * tot['loss_fraction']:.1f} %), rejected {tot['rejected']}",
    ]
    if s["rejected_messages"]:
        lines.append(f"  messages rdv up rejected (malformed, or of another build's message "
                     f"version): {s['rejected_messages']}")
    if tot["missed_beacons"]:
        heard = tot["received"] + tot["missed_beacons"]
        lines.append(f"  beacons missed on the way (network, Zenoh, receive ring; summed "
                     f"over receivers): {tot['missed_beacons']} "
                     f"({100 * tot['missed_beacons'] / heard:.2f} %)")
    if tot["missed_odometry"]:
        lines.append(f"  odometry missed by the agents: {tot['missed_odometry']} (lost on the way, "
                     "or replaced before their process got to it)")
    orbit = s.get("orbit")
    if orbit is not None:
        lines.append(f"  aircraft {orbit['ids']}: all within {orbit['spread_m']:.0f} m of "
                     f"[{orbit['centre_m'][0]:.0f}, {orbit['centre_m'][1]:.0f}] (limit R + δ "
                     f"= {orbit['limit_m']:.0f} m, R = {orbit['loiter_radius_m']:.0f} m); "
                     "distances " + ", ".join(f"{d:.0f}" for d in orbit["distances_m"]) + " m")
    if air is not None:
        for i, a in sorted(air["aircraft"].items(), key=lambda kv: int(kv[0])):
            rate = a["command_rate_hz"]
            lag, p95 = a["max_bridge_lag_s"], a["lag_p95_s"]
            bridge = a["bridge"] or {}
            lines.append(
                f"  aircraft {i}: {a['interface'] or '-'} in {a['mode'] or '-'}, "
                f"{a['commands_sent']} commands ({'-' if rate is None else f'{rate:.2f}'} Hz of "
                f"{a['expected_rate_hz'] or 0:g}), {a['refused']} refused, "
                f"{a['failsafe_entries']} failsafe entries, lag p95 "
                f"{'-' if p95 is None else f'{p95:.1f}'} s (max "
                f"{'-' if lag is None else f'{lag:.1f}'} s), "
                f"{bridge.get('ignored_total', '-')} ignored by the autopilot, "
                f"{'signed' if bridge.get('signed') else 'UNSIGNED'} link")
    travelled = [a["travelled_m"] for a in s["agents"].values() if a["travelled_m"] is not None]
    if travelled:
        lines.append(f"  distance travelled: mean {np.mean(travelled):.2f} m, min "
                     f"{min(travelled):.2f}, max {max(travelled):.2f}")
    return "\n".join(lines)
