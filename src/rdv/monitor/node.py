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
from dataclasses import dataclass, field, replace
from pathlib import Path

from rdv.comms import keys
from rdv.comms.config import ConfigError, field_float
from rdv.comms.output import check_output_path, default_recording
from rdv.comms.proc import has_display, parent_pid_from_env
from rdv.comms.receive import future_bound_s
from rdv.comms.session import (
    Bus,
    SessionOptions,
    add_session_arguments,
    identity_of,
    options_from_args,
)
from rdv.monitor.watch import Watch, announce

__all__ = ["LOG_LEVEL", "MonitorConfig", "add_arguments", "config_from_args", "main", "run"]

LOG_LEVEL = "INFO"

log = logging.getLogger("rdv.monitor")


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


def run(config: MonitorConfig) -> int:
    """Watch the swarm until stopped; returns 0."""
    from rdv.monitor import rerun_log

    spec = rerun_log.SinkSpec(rrd=config.rrd, spawn=config.spawn, connect=config.connect_url,
                              serve=config.serve, bind=config.bind, web_port=config.web_port)
    try:
        rec, web = rerun_log.open_recording(spec, air=config.air,
                                            name=f"rdv swarm {config.swarm}")
    except ConnectionError as err:                 # the web viewer could not listen
        raise ConfigError("--serve", str(err)) from None
    try:
        out = rerun_log.MonitorLog(rec, air=config.air, body_radii_m=dict(config.body_radii))
        announce(config, web)
        watch = Watch(config, out, log)
        try:
            bus = Bus(config.session)
        except BaseException:
            out.close()          # the file still gets its footer
            raise
        try:
            stats = watch.watch(bus)
        finally:
            bus.close()
            out.close()          # flush, and close the file with its footer
        watch.report(stats)
        return 0
    finally:
        if web is not None:
            web.close()
