"""``rdv agent``: parse flags (and optionally a scenario), build the config, run.

    rdv agent --swarm NAME --id ID --kind KIND [--eps E --L L --gains A.. --rate HZ ...]
    rdv agent --swarm NAME --scenario FILE --ids 0-99     # several agents, one process
    rdv agent --swarm NAME --id 1 --kind fixed_wing --mavlink udpout:127.0.0.1:14561 \
        --origin 47.4,8.5,0 [--launch]                    # flies a MAVLink vehicle

With ``--scenario`` each agent's parameters, kind and impairment come from the
scenario; flags given explicitly override them for every agent of the process.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from rdv.agent.node import RX_PERIOD_S
from rdv.comms import keys
from rdv.comms.config import ConfigError, parse_origin
from rdv.comms.proc import parent_pid_from_env
from rdv.comms.session import add_session_arguments, identity_of, options_from_args
from rdv.scenario import AgentParams, load_scenario

__all__ = ["LOG_LEVEL", "add_arguments", "config_from_args", "main"]

LOG_LEVEL = "INFO"


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = AgentParams(agent_id=0)
    p.add_argument("--swarm", required=True, help="swarm name (keys live under rdv/<swarm>/)")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--id", type=int, help="this agent's id")
    who.add_argument("--ids", help="several independent agents in this process, e.g. 0-99")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="take each agent's parameters and impairment from this scenario")
    p.add_argument("--kind", default=None, help=f"body kind (default {d.kind})")
    p.add_argument("--eps", type=float, default=None, help=f"ε, metres (default {d.eps_m:g})")
    p.add_argument("--L", type=int, default=None, help=f"priority neighbours (default {d.L})")
    p.add_argument("--gains", type=float, nargs="+", default=None, metavar="A",
                   help="gain a_ij: one value, or one per rank (default 1)")
    p.add_argument("--rate", type=float, default=None,
                   help=f"beacon rate, Hz of sim time (default {d.rate_hz:g})")
    p.add_argument("--control-rate", type=float, default=None,
                   help="guidance/command rate, Hz (default: the beacon rate)")
    p.add_argument("--stale", type=float, default=None,
                   help=f"drop table entries older than this, sim s (default {d.stale_s:g})")
    p.add_argument("--status-rate", type=float, default=None,
                   help=f"status messages per sim second (default {d.status_rate_hz:g})")
    p.add_argument("--rx-period", type=float, default=RX_PERIOD_S, metavar="S",
                   help="wall s between drains of the beacon buffer: at most the latency "
                        f"it adds, at fewer wake-ups (default {RX_PERIOD_S:g})")
    p.add_argument("--mavlink", default=None, metavar="URL",
                   help="fixed_wing: the vehicle's MAVLink connection: udpout:HOST:PORT "
                        "(reach a vehicle listening there), udpin:HOST:PORT (listen), "
                        "tcp:HOST:PORT (connect, as to SITL's 5760; reconnects), "
                        "tcpin:HOST:PORT (listen for it), or the flight controller's "
                        "serial port: /dev/ttyAMA0 (57600 baud), /dev/ttyAMA0,921600 or "
                        "serial:/dev/ttyAMA0:921600")
    p.add_argument("--origin", default=None, metavar="LAT,LON[,ALT_M]",
                   help="fixed_wing: the swarm's geodetic origin (default: the scenario's)")
    p.add_argument("--signing-key", default=None, metavar="HEX",
                   help="fixed_wing: MAVLink 2 signing key, 64 hex digits")
    p.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="MAVLink 2 signing key from a file (64 hex digits, mode 0600): "
                        "keeps the key out of the command line")
    p.add_argument("--launch", action="store_true", default=None,
                   help="fixed_wing: take the vehicle off first (mode TAKEOFF, arm, climb "
                        "to --launch-alt), if it is not already flying; without it (and "
                        "without launch = true in the scenario's control table) the agent "
                        "never arms and only takes over a vehicle armed and airborne")
    p.add_argument("--launch-alt", type=float, default=None, metavar="M",
                   help="fixed_wing: the take-off altitude, m above home (TKOFF_ALT; "
                        "default: the control table's launch_alt_m, 50)")
    add_session_arguments(p)


def config_from_args(args: argparse.Namespace):
    from rdv.agent.node import AgentProcessConfig

    try:
        ids = (args.id,) if args.id is not None else keys.parse_ids(args.ids)
    except ValueError as err:
        raise ConfigError("--ids", str(err)) from None
    overrides = {k: v for k, v in {
        "kind": args.kind, "eps_m": args.eps, "L": args.L,
        "gains": tuple(args.gains) if args.gains else None, "rate_hz": args.rate,
        "control_rate_hz": args.control_rate, "stale_s": args.stale,
        "status_rate_hz": args.status_rate}.items() if v is not None}
    flag = {"kind": "--kind", "eps": "--eps", "L": "--L", "gains": "--gains", "rate": "--rate",
            "control_rate": "--control-rate", "stale": "--stale", "status_rate": "--status-rate",
            "id": "--id"}
    agents = []
    if args.scenario:
        scn = load_scenario(args.scenario)
        for i in ids:
            try:
                spec = scn.agent(i)
            except KeyError:
                raise ConfigError("--ids" if args.ids else "--id",
                                  f"agent {i} is not in {scn.source}") from None
            fields = {**_params_dict(spec.params), **overrides}
            agents.append(_params(fields, flag))
    else:
        for i in ids:
            agents.append(_params({"agent_id": i, **overrides}, flag))
    if any(a.kind == "fixed_wing" for a in agents):
        return _fixed_wing_config(args, agents, scn if args.scenario else None)
    for flag, value in (("--mavlink", args.mavlink), ("--launch", args.launch),
                        ("--launch-alt", args.launch_alt)):
        if value is not None:
            raise ConfigError(flag, "only a fixed_wing agent flies a MAVLink vehicle")
    session = options_from_args(args, identity_of("agent", args.swarm, ids))
    return AgentProcessConfig(swarm=args.swarm, agents=tuple(agents), session=session,
                              parent_pid=parent_pid_from_env(), rx_period_s=args.rx_period)


def _fixed_wing_config(args: argparse.Namespace, agents: list[AgentParams], scn):
    """One fixed-wing agent: its vehicle's URL and the swarm's geodetic origin."""
    from rdv.agent.fixed_wing import FixedWingConfig
    from rdv.mavlink.io import parse_url, signing_key_option

    if len(agents) != 1:
        raise ConfigError("--ids", "a fixed_wing agent flies one vehicle: give one --id")
    if args.mavlink is None:
        raise ConfigError("--mavlink", "a fixed_wing agent needs its vehicle's MAVLink URL")
    try:
        parse_url(args.mavlink)
    except ValueError as err:
        raise ConfigError("--mavlink", str(err)) from None
    if args.origin is not None:
        origin = parse_origin(args.origin)
    elif scn is not None and scn.geodetic_origin is not None:
        origin = scn.geodetic_origin
    else:
        raise ConfigError("--origin", "a fixed_wing agent needs the swarm's geodetic origin "
                          "(--origin, or geodetic_origin in the scenario)")
    key = signing_key_option(args.signing_key, path=args.signing_key_file)
    return FixedWingConfig(swarm=args.swarm, params=agents[0], mavlink=args.mavlink,
                           origin=origin,
                           session=options_from_args(args, identity_of("agent", args.swarm,
                                                                       [agents[0].agent_id])),
                           parent_pid=parent_pid_from_env(), signing_key=key,
                           launch=args.launch, launch_alt_m=args.launch_alt)


def _params_dict(p: AgentParams) -> dict:
    from dataclasses import fields

    return {f.name: getattr(p, f.name) for f in fields(p)}


def _params(fields: dict, flag: dict) -> AgentParams:
    try:
        return AgentParams(**fields)
    except ConfigError as err:
        raise ConfigError(flag.get(err.field, err.field), str(err).split(": ", 1)[-1]) from None


def _process(config: Any) -> Callable[[Any], int]:
    """The run function of the process ``config`` describes: the ground agents' loop, or
    one fixed-wing agent flying its vehicle (imported only then: it loads pymavlink)."""
    from rdv.agent.node import AgentProcessConfig, run

    if isinstance(config, AgentProcessConfig):
        return run
    from rdv.agent.fixed_wing import FixedWingConfig
    from rdv.agent.fixed_wing import run as fly

    if isinstance(config, FixedWingConfig):
        return fly
    raise TypeError(f"no agent process runs a {type(config).__name__}")


def main(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    run = _process(config)
    try:
        return run(config)
    except ConnectionError as err:
        raise ConfigError("--connect", str(err)) from None
