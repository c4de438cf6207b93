"""``rdv up [SCENARIO] [--swarm NAME] [--timeout S] [--speed K] [--json PATH] ...``

The launcher: it validates the scenario (a bad one exits 2 before anything starts),
starts the local Zenoh hub, spawns the world and then one process per agent (or
``--per-process N`` agents per process) as children in their own process group,
forwards their logs with a prefix (:mod:`rdv.deploy.supervisor`), prints progress, and
stops when the convergence judge (:mod:`rdv.deploy.judge`) says so: at convergence
(diameter ≤ δ held for ``hold`` sim seconds, with every expected agent present; for
bodies with a size, *gathered*: every body within the scenario's gathering radius of one
common centre and no contact), when
every agent is gone (their liveliness tokens: within a second of the last one dying),
when the sim clock stalls, or at ``--timeout`` (sim seconds). It prints the summary
(:mod:`rdv.deploy.summary`) and exits 0 only if the swarm converged.

What it hears comes through its typed inbox (:class:`rdv.comms.inbox.Inbox`): each message
is decoded, checked against its key's owner and, stamped more than the scenario's
``future_s`` after the world clock (which it follows from t = 0 with a
:class:`rdv.comms.receive.ClockFollower`), refused; refusals are counted by reason and
source key, and the summary reports them with the world's and the agents' own.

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
with a fresh key of its own (one per aircraft: its bridge and its agent;
``--no-mavlink-signing`` turns it off), handed to the two in a 0600 file of a private
0700 run directory that is removed at exit, never on a command line. Progress, summary
and JSON show the aircraft's own measures, and a run whose aircraft flew degraded says so
(:mod:`rdv.deploy.aircraft`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import queue
import re
import secrets
import shutil
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from rdv.comms import keys, pki
from rdv.comms.config import ConfigError, field_float, field_int
from rdv.comms.identity import Identity
from rdv.comms.inbox import Inbox
from rdv.comms.messages import AgentStatus, Beacon, Clock, Metrics, VehicleStatus, Voices
from rdv.comms.output import check_output_path, default_recording, viewer_command, write_json
from rdv.comms.proc import has_display
from rdv.comms.receive import ClockFollower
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
from rdv.deploy.judge import Judge, View, judge_params
from rdv.deploy.local_run import LocalRun
from rdv.deploy.router import TlsRefusals
from rdv.deploy.summary import RunState, human, in_convex_hull, summary, totals
from rdv.deploy.supervisor import Child, Supervisor
from rdv.scenario import Scenario, load_scenario

__all__ = ["UpConfig", "add_arguments", "config_from_args", "in_convex_hull", "main", "run"]

DEFAULT_SCENARIO = "ten"
TOPOLOGIES = ("star", "mesh")
_CLOCK_STALL_WALL_S = 60.0
# Before the clock starts, how long rdv up and its world wait for the next agent to join:
# the scenario's [world] start_timeout, or this much per process rdv up starts if longer.
# A loaded 2-core machine (load 30) once brought no agent of twenty TLS processes up
# within 60 s: they all import, open their sessions and handshake with the router at once.
_START_WALL_S_PER_PROCESS = 6.0
_FINAL_STATUS_WAIT_S = 1.0      # wall s the teardown waits for stopped agents' last status
_RDV = [sys.executable, "-m", "rdv"]
_RECORDINGS_HELP = "$XDG_DATA_HOME/rdv/recordings"


@dataclass(frozen=True)
class UpConfig:
    scenario: Scenario
    swarm: str
    timeout_s: float
    speed: float
    json_path: Path | str | None = None   # the summary's file, or "-" for stdout
    local_ids: tuple[int, ...] = ()
    per_process: int = 1
    mode: str = "peer"            # the launcher's Zenoh mode: peer (it starts the hub) or
    connect: tuple[str, ...] = () # client (of a router elsewhere); the endpoints given
    listen: tuple[str, ...] = ()
    multicast: bool = True
    insecure: bool = False        # no TLS, no access control (say so first)
    pki_dir: Path | None = None   # every process's credentials (None: a fresh CA per run)
    log_level: str = "WARNING"    # the launcher's, and so its children's (rdv -v: INFO)
    progress: bool = True         # the progress line on stderr (off with -q)
    progress_every_wall_s: float = 2.0
    monitor: bool = True          # start `rdv monitor` (viewer with a display, else a file)
    rrd: Path | None = None       # the monitor's recording (default: output.default_recording)
    topology: str = "star"        # peer mode: a router child as hub, or a mesh of peers
    mavlink_signing: bool = True  # sign every aircraft's MAVLink link (a key per link)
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
    p.add_argument("--json", default=None, metavar="PATH|-",
                   help="write the summary as JSON to PATH, or to stdout with '-' (the "
                        "human summary then goes to stderr)")
    p.add_argument("--no-monitor", action="store_true",
                   help="do not start the Rerun monitor (by default it spawns a viewer when "
                        "there is a display, else records to a file)")
    p.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="the monitor records to FILE.rrd (default without a display: "
                        f"{_RECORDINGS_HELP}/<swarm>.rrd)")
    p.add_argument("--agents", default=None, metavar="IDS",
                   help="start only these scenario agents here (e.g. 0-4; others run "
                        "elsewhere with `rdv agent`)")
    p.add_argument("--per-process", type=int, default=1, metavar="N",
                   help="agents per agent process (default 1: one process per agent)")
    p.add_argument("--topology", choices=TOPOLOGIES, default="star",
                   help="peer mode: star, every process a client of a router child (the "
                        "default), or mesh, every process a peer linked to every other")
    p.add_argument("--no-mavlink-signing", action="store_true",
                   help="aircraft: run the MAVLink links unsigned (by default each link is "
                        "signed with a fresh key of its own)")
    add_session_arguments(p)


def config_from_args(args: argparse.Namespace) -> UpConfig:
    # Where the results go is checked before anything starts.
    if args.json is not None:
        check_output_path(args.json, "--json", stdout_ok=True)
    if args.rrd is not None:
        check_output_path(args.rrd, "--rrd", suffix=".rrd")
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
                    log_level=args.log_level, progress=not args.quiet,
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


# --------------------------------------------------------------------------- events


class _Events:
    """The launcher's event pump: its inbox's handlers, which fill a :class:`RunState`
    with the newest valid messages (and count what they refuse)."""

    def __init__(self, scn: Scenario, inbox: Inbox) -> None:
        self.scn = scn
        self.inbox = inbox
        self.reject = inbox.rejections
        self.st = RunState(aircraft=AircraftTracker(scn.vehicle_ids) if scn.vehicle_ids
                           else None)
        self.clock = ClockFollower(scn.future_s, start_s=0.0)   # our world starts at 0
        self.ids = frozenset(scn.ids)

    def subscribe(self, bus: Bus, swarm: str) -> None:
        msgs, raw = self.inbox.messages, self.inbox.raw
        bus.subscribe(keys.metrics(swarm), msgs(Metrics, self.on_metrics))
        bus.subscribe(keys.statuses_all(swarm), msgs(AgentStatus, self.on_status))
        bus.subscribe(keys.clock(swarm), msgs(Clock, self.on_clock))
        bus.subscribe_liveliness(keys.alive_all(swarm), raw(self.on_alive))
        bus.subscribe_liveliness(keys.world_alive(swarm), raw(self.on_world))
        bus.subscribe(keys.router_voices(swarm), msgs(Voices, self.on_voices))
        if self.scn.vehicle_ids:
            bus.subscribe(keys.beacons_all(swarm), msgs(Beacon, self.on_beacon))
            bus.subscribe(keys.vehicles_all(swarm), msgs(VehicleStatus, self.on_vehicle))

    def pump(self, timeout_s: float, budget_s: float = 0.25) -> None:
        """Apply what has arrived: wait up to ``timeout_s`` for the first item, then drain
        for at most ``budget_s`` wall seconds (a backlog is left for the next call, so
        neither the progress loop nor the teardown's deadline waits on it)."""
        self.inbox.drain(timeout_s=timeout_s, budget_s=budget_s)

    def on_clock(self, key: str, c: Clock) -> None:
        st = self.st
        if st.frozen:
            return
        if not self.clock.offer(c.t, c.speed):
            self.reject(key, "future", f"clock stamped t = {c.t:g} s")
            return
        if st.clock is None or c.t >= st.clock.t:
            st.clock = c
        if c.t > 0.0 and st.clock_started_wall is None:
            st.clock_started_wall = time.monotonic()
        if st.aircraft is not None:
            st.aircraft.on_clock(st.clock.t)

    def on_metrics(self, key: str, m: Metrics) -> None:
        st = self.st
        if st.frozen or self.clock.refuse_ahead(key, "metrics", m.t, self.reject):
            return
        st.contact_events.extend((m.t, i, j) for i, j in m.contact_pairs)
        st.note_bounds(m)
        if st.metrics is None or m.t >= st.metrics.t:
            st.metrics = m
            for i, d, pos in zip(m.ids, m.travelled, m.positions, strict=True):
                st.travelled[i] = d
                st.positions[i] = pos

    def on_status(self, key: str, s: AgentStatus) -> None:
        if self.clock.refuse_ahead(key, "status", s.t, self.reject):
            return
        held = self.st.statuses.get(s.src)
        if held is None or (s.t, s.seq) >= (held.t, held.seq) or s.final:
            self.st.statuses[s.src] = s
            if not self.st.frozen:
                self.st.voices.status(s)
                self.st.voices.update(self.st.t)

    def on_voices(self, key: str, v: Voices) -> None:
        """The router's word on who speaks with two voices (rdv.comms.voices)."""
        if not self.st.frozen:
            self.st.voices.router(v)
            self.st.voices.update(self.st.t)

    def on_alive(self, key: str, alive: bool) -> None:
        i = keys.agent_id_from_key(key)
        if self.st.frozen or i not in self.ids:
            return
        if alive:
            self.st.alive.add(i)
            self.st.ever_alive.add(i)
        else:
            self.st.alive.discard(i)

    def on_world(self, key: str, alive: bool) -> None:
        self.st.world_up = bool(alive)

    def on_beacon(self, key: str, b: Beacon) -> None:
        """A beacon for the orbit criterion: one of the scenario's aircraft's, in its
        dimension, not stamped ahead of the world clock (one such beacon would otherwise
        pin that aircraft's entry)."""
        st, scn = self.st, self.scn
        if st.frozen:
            return
        if b.src not in scn.vehicle_ids:
            self.reject(key, "sender", f"agent {b.src} is not one of the scenario's aircraft")
        elif len(b.position) != scn.dim:
            self.reject(key, "dimension", f"a {len(b.position)}-D beacon in a {scn.dim}-D swarm")
        elif not self.clock.refuse_ahead(key, "beacon", b.t, self.reject):
            if (held := st.beacons.get(b.src)) is None or b.t >= held.t:
                st.beacons[b.src] = b
            if st.aircraft is not None:
                st.aircraft.on_beacon(b, st.t if st.clock is not None else None)

    def on_vehicle(self, key: str, v: VehicleStatus) -> None:
        """How an aircraft flies its vehicle (its measures for the summary)."""
        if self.clock.refuse_ahead(key, "vehicle status", v.t, self.reject):
            return
        if self.st.aircraft is not None:
            self.st.aircraft.on_status(v)


# --------------------------------------------------------------------------- the run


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
    monitor = _supervisor(log_q)         # the monitor: stopped after the others, it records
    refusals = TlsRefusals(lambda line: log_q.put((False, line)))   # off the hub's log
    hub_router = Supervisor(             # the star's router: stopped last, it carries the others
        refusals, on_stdout=lambda line: (refusals.count(line), log_q.put((True, line))))
    plan = agent_process_groups(config.scenario, config.local_ids, config.per_process)
    with _credentials(config, [ids for _, ids in plan]) as creds:
        try:
            return _run(config, log_q, monitor, hub_router, refusals, plan, creds)
        finally:                         # whatever escaped _run: nothing outlives the launcher
            monitor.teardown()
            hub_router.teardown()


def _hub(config: UpConfig, security: Security | None
         ) -> tuple[SessionOptions, SessionOptions, tuple[str, ...]]:
    """(the launcher's own session, the children's, the hub's endpoints: none unless
    the launcher or its router child is the hub, in peer mode)."""
    if config.mode != "peer":
        own = SessionOptions(mode="client", connect=config.connect, multicast=config.multicast,
                             security=security)
        return own, own, ()
    proto = "tcp" if security is None else "tls"
    hub_eps = config.listen or (loopback_endpoint(free_tcp_port(), proto),)
    if config.topology == "star":
        own = SessionOptions(mode="client", connect=hub_eps, multicast=False,
                             security=security)
        return own, own, hub_eps
    own = SessionOptions(mode="peer", connect=config.connect, listen=hub_eps,
                         multicast=config.multicast, security=security)
    local_only = endpoints_are_loopback([*hub_eps, *config.connect])
    child = SessionOptions(mode="peer", connect=(*hub_eps, *config.connect),
                           listen=(f"{proto}/127.0.0.1:0",) if local_only else
                           (f"{proto}/0.0.0.0:0",), multicast=config.multicast,
                           security=security)
    return own, child, hub_eps


class _Swarm:
    """The world and the agents this launcher runs: their command lines, the agents still
    to join (at their scenario time), and who is expected to be present."""

    def __init__(self, config: UpConfig, children: Supervisor, zargs: list[str],
                 plan: list[tuple[float, tuple[int, ...]]]) -> None:
        self.config = config
        self.run_dir: Path | None = None      # aircraft: the keys and the bridges' stats
        self.scn = config.scenario
        self.children = children
        self.zargs = zargs
        self.common = ["--swarm", config.swarm, "--scenario",
                       str(Path(self.scn.source).resolve())]
        self.pending = list(plan)           # (join time, the ids of one process), to start
        # How long the world (and rdv up) wait for the next agent to join before the clock
        # starts (see _START_WALL_S_PER_PROCESS).
        self.start_wall_s = max(self.scn.world.start_timeout_wall_s,
                                _START_WALL_S_PER_PROCESS * len(plan))
        self.remote = set(self.scn.ids) - set(config.local_ids)
        if self.scn.vehicle_ids:
            self.run_dir = Path(tempfile.mkdtemp(prefix=f"rdv-{config.swarm}-"))  # 0700, ours

    def link_signing(self, agent_id: int) -> list[str]:
        """The signing flags of aircraft ``agent_id``'s MAVLink link, for its bridge and
        its agent: a fresh 32-byte key of that link alone, in a 0600 file of the run
        directory (a stolen key commands one aircraft at most). No flags with signing off."""
        if not self.config.mavlink_signing:
            return []
        from rdv.mavlink.io import write_signing_key_file

        assert self.run_dir is not None
        key_file = self.run_dir / f"mavlink-{agent_id}.key"
        write_signing_key_file(key_file, secrets.token_bytes(32))
        return ["--signing-key-file", str(key_file)]

    def close(self) -> dict[int, dict[str, Any]]:
        """Remove the run directory (the keys go with it); the bridges' stats, by id."""
        if self.run_dir is None:
            return {}
        stats = _bridge_stats(self.run_dir)
        shutil.rmtree(self.run_dir, ignore_errors=True)
        self.run_dir = None
        return stats

    def _argv(self, command: str, *args: str) -> list[str]:
        return [*_RDV, command, *self.common, *args, "--log-level", self.config.log_level,
                *self.zargs]

    def spawn_world(self) -> Child:
        return self.children.spawn("world", self._argv(
            "world", "--speed", repr(self.config.speed), "--start-timeout",
            repr(self.start_wall_s)))

    def spawn_due(self, t: float) -> None:
        """Start the agent processes due to join by sim time ``t`` (the plan's groups: a
        bridge and an agent per fixed-wing agent)."""
        due = [ids for t0, ids in self.pending if t0 <= t + 1e-9]
        if not due:
            return
        self.pending = [(t0, ids) for t0, ids in self.pending if ids not in due]
        for ids in due:
            if ids[0] in self.scn.vehicle_ids:
                a = self.scn.agent(ids[0])
                assert self.run_dir is not None
                signing = self.link_signing(a.agent_id)
                url = _spawn_vehicle(self.children, self.config.swarm, self.scn, a, self.zargs,
                                     self.run_dir, signing)
                self.children.spawn(f"agent {a.agent_id}", self._argv(
                    "agent", "--id", str(a.agent_id), "--mavlink", url, *signing), ids)
                continue
            idtext = keys.format_ids(ids)
            name = f"agent {idtext}" if len(ids) <= 3 else f"agents {ids[0]}..{ids[-1]}"
            self.children.spawn(name, self._argv("agent", "--ids", idtext), ids)

    def view(self, st: RunState, wall_s: float) -> View:
        """What the judge needs: the agents running here and the others alive elsewhere
        are expected; joins are pending here, or elsewhere until each was seen."""
        return View(t_s=st.t, wall_s=wall_s, metrics=st.metrics,
                    expected=frozenset(self.children.running_ids() | (self.remote & st.alive)),
                    pending=bool(self.pending) or not self.remote <= st.ever_alive,
                    alive=frozenset(st.alive), ever_alive=frozenset(st.ever_alive),
                    aircraft=st.beacons)


def _run(config: UpConfig, log_q: queue.SimpleQueue, monitor: Supervisor,
         hub_router: Supervisor, refusals: TlsRefusals,
         plan: list[tuple[float, tuple[int, ...]]], creds: _Credentials) -> int:
    scn = config.scenario
    con = _Console(log_q, verbose=config.log_level in ("DEBUG", "INFO"),
                   progress=config.progress)
    security = creds.security
    if security is None:
        con.say("rdv up: INSECURE (--insecure): no TLS, no authentication, no access "
             "control; anyone who reaches the network can join or steer this swarm")
    children = _supervisor(log_q)
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    inbox = Inbox(logger=None, what="rdv up refused")
    ev = _Events(scn, inbox)
    st = ev.st
    own, child_opts, hub_eps = _hub(config, security)
    swarm = _Swarm(config, children, child_opts.to_args(creds.pki_dir), plan)
    judge = Judge(judge_params(scn, config.timeout_s, _CLOCK_STALL_WALL_S, swarm.start_wall_s))
    t_wall0 = time.monotonic()
    reason = "interrupted"
    bus = None
    rrd = None
    try:
        bus = _open_hub(config, own, hub_eps, hub_router, inbox, plan, creds)
        ev.subscribe(bus, config.swarm)
        if creds.local is not None and hub_eps:
            creds.local.record_hub(hub_eps)       # local tools find the run by its name
        con.say(f"rdv up: scenario {scn.name!r} ({len(scn.agents)} agents, "
             f"{len(config.local_ids)} here), swarm {config.swarm!r}, speed "
             f"{'lockstep' if config.speed == 0 else f'{config.speed:g}x'}, timeout "
             f"{config.timeout_s:g} s"
             + (f", hub {hub_eps[0]} ({config.topology})" if hub_eps else "")
             + (", mutual TLS and access control" if security is not None else ""))
        for warning in scn.warnings:
            con.say(f"rdv up: warning: {warning}")
        rrd = _start_monitor(config, monitor, con, swarm.zargs)
        world = swarm.spawn_world()
        deadline = time.monotonic() + swarm.start_wall_s
        while not st.world_up and not inbox.stopped:
            ev.pump(0.1)
            con.forward()
            if world.proc.poll() is not None:
                raise RuntimeError(f"the world exited with status {world.proc.returncode}")
            if gone := hub_router.exited():
                raise RuntimeError(gone)
            if time.monotonic() > deadline:
                raise RuntimeError(f"the world did not come up within "
                                   f"{swarm.start_wall_s:g} s")
        swarm.spawn_due(0.0)
        last_progress = 0.0
        reason = "timeout"
        while not inbox.stopped:
            ev.pump(0.1)
            con.forward()
            now = time.monotonic()
            swarm.spawn_due(st.t)
            if world.proc.poll() is not None:
                reason = f"the world exited (status {world.proc.returncode})"
                break
            if gone := hub_router.exited():
                reason = gone
                break
            view = swarm.view(st, now)
            verdict = judge.step(view)
            if verdict is not None:
                reason = verdict
                break
            if now - last_progress >= (0.25 if con.tty else config.progress_every_wall_s):
                last_progress = now
                ground = view.expected - scn.vehicle_ids
                con.progress(_progress_line(st, judge, len(scn.agents) - len(scn.vehicle_ids),
                                            ground, aircraft_only=not ground and
                                            bool(scn.vehicle_ids)))
        if inbox.stopped:
            reason = f"interrupted ({inbox.stop_reason})"
    except RuntimeError as err:
        reason = str(err)
    finally:
        st.frozen = True
        st.stopped_wall = time.monotonic()
        monitor.signal_all(signal.SIGTERM)   # it records the others' ends, then exits
        _stop_swarm(children, hub_router, ev if bus is not None else None)
        con.forward()
        if bus is not None:
            bus.close()
        for s, h in old.items():
            signal.signal(s, h)
        bridge_stats = swarm.close()
        if st.aircraft is not None:
            st.aircraft.bridge_stats = bridge_stats
    try:
        exit_codes = {i: c.proc.returncode for c in children.children for i in c.ids}
        result = summary(scn, config.swarm, config.speed, st, judge, reason,
                         time.monotonic() - t_wall0, exit_codes, inbox.rejections,
                         config.degraded,
                         refusals.counts() if security is not None and hub_router.children
                         else None)
    finally:
        monitor.teardown()          # it has been closing its file meanwhile
        hub_router.teardown()
        con.forward()
    result["recording"] = str(rrd) if rrd is not None else None
    if config.json_path is not None:
        write_json(result, config.json_path)
    text = human(result)
    if rrd is not None:
        text += f"\n  recording {rrd}; open it with: {viewer_command(rrd)}"
    con.result(text, stdout=str(config.json_path) != "-")
    if reason.startswith("interrupted"):
        return 130
    return 0 if result["converged"] else 1


def _open_hub(config: UpConfig, own: SessionOptions, hub_eps: tuple[str, ...],
              hub_router: Supervisor, inbox: Inbox,
              plan: list[tuple[float, tuple[int, ...]]], creds: _Credentials) -> Bus:
    """The launcher's session: through the star's router child (started here, with the
    swarm's TLS and access control unless insecure), or as the mesh's hub, or as a
    client of the routers it was told to connect to."""
    if hub_eps:
        check_listen_free(hub_eps)
    if hub_eps and config.topology == "star":
        router_args = [*_RDV, "router", "--listen", *hub_eps]
        if config.connect:
            router_args += ["--connect", *config.connect]
        if not config.multicast:
            router_args.append("--no-multicast")
        if creds.security is None:
            router_args.append("--insecure")
        else:
            router_args += ["--swarm", config.swarm, "--scenario",
                            str(Path(config.scenario.source).resolve()), "--pki",
                            str(creds.pki_dir), "--log-level", config.log_level]
            router_args += [a for _, ids in plan if len(ids) > 1
                            for a in ("--agent-group", keys.format_ids(ids))]
        return _open_via_router(own, hub_router.spawn("router", router_args), inbox)
    try:
        return Bus(own)
    except ConnectionError as err:
        raise ConfigError("--connect" if own.mode == "client" else "--listen",
                          str(err)) from None


def _stop_swarm(children: Supervisor, hub_router: Supervisor, ev: _Events | None) -> None:
    """Tear the world and the agents down (pumping events meanwhile, with ``ev``), then
    wait a moment for the final statuses of the agents that stopped cleanly: the last
    one may still be on its way (through the router, in a star) when its process has
    exited, and only a live router can still carry it."""
    stopping = children.running_ids()
    children.teardown(wait_hook=None if ev is None else ev.pump)
    stopping &= {i for c in children.children if c.proc.returncode == 0 for i in c.ids}
    if ev is None:
        return
    if not hub_router.exited():
        deadline = time.monotonic() + _FINAL_STATUS_WAIT_S
        st = ev.st
        while time.monotonic() < deadline and not all(
                i in st.statuses and st.statuses[i].final for i in stopping):
            ev.pump(0.05)
    ev.pump(0.0, budget_s=1.0)


def _open_via_router(opts: SessionOptions, router: Child, inbox: Inbox,
                     timeout_s: float = 30.0) -> Bus:
    """The launcher's client session to the star's router, which is still starting."""
    deadline = time.monotonic() + timeout_s
    while True:
        inbox.drain()
        if inbox.stopped:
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


def _start_monitor(config: UpConfig, children: Supervisor, con: _Console,
                   zargs: list[str]) -> Path | None:
    """Spawn `rdv monitor` (before the world, so it sees the run from t = 0) and wait for
    its subscriptions (its "watching swarm" line on stdout, 30 s at most). Returns its
    file: ``--rrd``, else without a display the swarm's file in the recordings directory
    (:func:`rdv.comms.output.default_recording`).

    ``children`` holds the monitor alone, in its own process group: it is signalled with
    the others and waits (1.5 s at most) for the world and the agents to go, so it records
    their final statuses, then closes its file; it is reaped after the summary."""
    if not config.monitor:
        return None
    rrd = config.rrd
    sink = ["--spawn"] if has_display() else []      # and the file too, if --rrd
    if rrd is None and not sink:
        rrd = check_output_path(default_recording(config.swarm), "--rrd",
                                make_parents=True)
    if rrd is not None:
        sink += ["--rrd", str(rrd)]
    mon = children.spawn("monitor", [*_RDV, "monitor", "--swarm", config.swarm, "--scenario",
                                     str(Path(config.scenario.source).resolve()), *sink,
                                     "--log-level", config.log_level, *zargs])
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and mon.proc.poll() is None:
        said = con.forward(timeout_s=0.1)
        if any(line.startswith("[monitor]") and "watching swarm" in line for line in said):
            break
    else:
        con.say("rdv up: the monitor is not ready (or exited); going on without waiting "
                "for it")
    return rrd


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


def _spawn_vehicle(children: Supervisor, swarm: str, scn: Scenario, a: Any,
                   zargs: list[str], run_dir: Path, signing: list[str]) -> str:
    """Start the bridge of fixed-wing agent ``a`` (its stats JSON in ``run_dir``); returns
    the URL its agent connects to."""
    port = free_udp_port()
    children.spawn(f"bridge {a.agent_id}",
                   [*_RDV, *vehicle_bridge_args(swarm, scn, a, port), *signing,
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


# A warning or an error that a child's library logs on its stdout (Zenoh's log goes there).
_LOG_WARNING = re.compile(r"\b(WARN|WARNING|ERROR)\b")


def _supervisor(log_q: queue.SimpleQueue) -> Supervisor:
    """Children whose logs (stderr) and results (stdout) reach ``log_q`` apart."""
    return Supervisor(lambda line: log_q.put((False, line)),
                      on_stdout=lambda line: log_q.put((True, line)))


class _Console:
    """What the launcher shows: its notices, its children's logs and its progress line on
    stderr (the line rewritten in place on a terminal, printed every few seconds
    otherwise), and its summary on stdout. A child's own results (its stdout: "router
    ready", the monitor's and the bridges' lines) are shown only when ``verbose``, but
    for the warnings and errors a library logs there (Zenoh's); its logs on stderr come
    at the launcher's level anyway (it runs at it)."""

    def __init__(self, log_q: queue.SimpleQueue, *, verbose: bool, progress: bool,
                 err: TextIO | None = None, out: TextIO | None = None) -> None:
        self.log_q = log_q
        self.verbose = verbose
        self.show_progress = progress
        self.err = err or sys.stderr
        self.out = out or sys.stdout
        self.tty = self.err.isatty()
        self._line = ""                 # the progress line, on a terminal
        self._waiting = False           # "waiting for metrics..." already said

    def _clear(self) -> None:
        if self.tty and self._line:
            self.err.write("\r\033[K")
            self._line = ""

    def say(self, text: str) -> None:
        self._clear()
        self.err.write(text + "\n")
        self.err.flush()

    def forward(self, timeout_s: float = 0.0) -> list[str]:
        """Show what the children logged meanwhile (waiting up to ``timeout_s`` for the
        first line); returns the lines of their stdout that came."""
        lines: list[str] = []
        out: list[str] = []
        try:
            item = self.log_q.get(timeout=timeout_s) if timeout_s > 0 else \
                self.log_q.get_nowait()
            while True:
                is_out, line = item
                if is_out:
                    out.append(line)
                if self.verbose or not is_out or _LOG_WARNING.search(line):
                    lines.append(line)
                item = self.log_q.get_nowait()
        except queue.Empty:
            pass
        if lines:
            self.say("\n".join(lines))
        return out

    def progress(self, line: str | None) -> None:
        """The progress line (None: nothing to show yet, said once)."""
        if not self.show_progress:
            return
        if line is None:
            if self._waiting:
                return
            self._waiting = True
            line = "  waiting for the world's first metrics..."
        if self.tty:
            self.err.write("\r\033[K" + line)
            self._line = line
        else:
            self.err.write(line + "\n")
        self.err.flush()

    def result(self, text: str, stdout: bool = True) -> None:
        """The summary: on stdout (on stderr when stdout carries the JSON)."""
        self._clear()
        self.err.flush()
        stream = self.out if stdout else self.err
        stream.write(text + "\n")
        stream.flush()


def _progress_line(st: RunState, judge: Judge, bodies: int, expected: frozenset[int] = frozenset(),
                   *, aircraft_only: bool = False) -> str | None:
    """One progress line. ``alive A/N``: the world's bodies of the scenario's N ground
    agents (never more than N); then the bodies that failed, and those present while the
    process of their agent is not running (someone else holds its token)."""
    m = st.metrics
    tot = totals(st.statuses)
    lossp = 100.0 * tot["dropped"] / tot["received"] if tot["received"] else 0.0
    rate = f"{st.clock.rate:.1f}x" if st.clock is not None else "-"
    if aircraft_only and st.aircraft is not None:
        return (f"  t = {st.t:7.2f} s ({rate})  {st.aircraft.progress(judge.orbit)}  beacons "
                f"rx {tot['received']} dropped {tot['dropped']} ({lossp:.0f} %)")
    if m is None:
        return None
    line = (f"  t = {m.t:7.2f} s ({rate})  alive {m.alive}/{bodies}"
            + (f" (failed {_ids(m.failed)})" if m.failed else "")
            + (f" (no process: {_ids(stray)})" if expected and
               (stray := sorted(set(m.ids) - expected)) else "")
            + "  diameter "
            f"{m.diameter:8.3f} m  d_xm {m.dxm:7.3f} m  beacons rx {tot['received']} "
            f"dropped {tot['dropped']} ({lossp:.0f} %)")
    if m.gap is not None:
        line += f"  gap {m.gap:6.3f} m  contacts {m.contacts}"
    if conflicted := st.voices.now():
        line += f"  two voices: {_ids(sorted(conflicted))}"
    return line


def _ids(ids: list[int] | tuple[int, ...]) -> str:
    return ",".join(map(str, ids[:5])) + (f",... ({len(ids)})" if len(ids) > 5 else "")
