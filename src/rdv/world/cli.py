"""``rdv world --swarm NAME --scenario FILE [--speed K] [zenoh options]``: the world process.

Parse flags, load the scenario into a :class:`rdv.world.core.WorldParams`, run.
"""

from __future__ import annotations

import argparse
import logging
import math

from rdv.comms.config import ConfigError
from rdv.comms.proc import parent_pid_from_env
from rdv.comms.session import add_session_arguments, identity_of, options_from_args

__all__ = ["LOG_LEVEL", "add_arguments", "config_from_args", "main"]

LOG_LEVEL = "INFO"     # a process: it says when it is up, joined, stopping


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", required=True, help="swarm name (keys live under rdv/<swarm>/)")
    p.add_argument("--scenario", required=True, metavar="FILE",
                   help="scenario TOML (a path, or the name of a shipped scenario)")
    p.add_argument("--speed", type=float, default=None, metavar="K",
                   help="sim seconds per wall second; 0: lockstep, as fast as the agents "
                        "allow (default: the scenario's)")
    p.add_argument("--max-time", type=float, default=None, metavar="S",
                   help="stop after S sim seconds (default: run until stopped)")
    p.add_argument("--quorum", type=int, default=None, metavar="N",
                   help="hold the clock until N agents joined (default: every agent the "
                        "scenario starts at t = 0)")
    p.add_argument("--start-timeout", type=float, default=None, metavar="S",
                   help="wall seconds to wait for that quorum (and for an agent due to join "
                        "later) before going on without it (default: the scenario's [world] "
                        "start_timeout, 60 s)")
    add_session_arguments(p)


def config_from_args(args: argparse.Namespace):
    from dataclasses import replace

    from rdv.scenario import load_scenario
    from rdv.world.core import world_params
    from rdv.world.node import WorldConfig

    scn = load_scenario(args.scenario)
    if args.speed is not None and not (args.speed >= 0.0):
        raise ConfigError("--speed", f"must be ≥ 0, got {args.speed}")
    params = world_params(scn, speed=args.speed, max_time_s=args.max_time)
    if args.quorum is not None:
        if args.quorum < 0:
            raise ConfigError("--quorum", f"must be ≥ 0, got {args.quorum}")
        params = replace(params, start_quorum=args.quorum)
    if args.start_timeout is not None:
        if not (args.start_timeout >= 0.0 and math.isfinite(args.start_timeout)):
            raise ConfigError("--start-timeout", f"must be finite and ≥ 0, got "
                                                 f"{args.start_timeout}")
        params = replace(params, start_timeout_wall_s=args.start_timeout)
    parent = parent_pid_from_env()
    if parent is None:       # started by hand: say what the scenario may not carry (rdv up
        for warning in scn.warnings:                      # says it for its children)
            logging.getLogger("rdv.world").warning("%s", warning)
    session = options_from_args(args, identity_of("world", args.swarm))
    return WorldConfig(swarm=args.swarm, params=params, session=session, parent_pid=parent)


def main(args: argparse.Namespace) -> int:
    from rdv.world.node import run

    config = config_from_args(args)
    try:
        return run(config)
    except ConnectionError as err:
        raise ConfigError("--connect", str(err)) from None
