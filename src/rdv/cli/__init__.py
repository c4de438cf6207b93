"""The ``rdv`` command: one console script, one subcommand per process or tool.

Each subcommand lives in its own module with two functions:

* ``add_arguments(parser)`` declares its flags;
* ``main(args) -> int`` builds the typed config and calls ``run(config)``.

Only the selected subcommand's module is imported, so ``rdv sim`` never pays for
importing Zenoh or Rerun. Bad input (argparse errors and :class:`ConfigError`) prints one
line, ``rdv <command>: error: <message>``, and exits with status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rdv.comms.config import ConfigError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("rdv.cli.sim", "whole-swarm simulator (one process, all agents)"),
    "paper": ("rdv.paper.cli", "reproduce the paper's figures and tables into a report"),
    "uav-bridge": ("rdv.uav_bridge.cli", "fixed-wing vehicle (JSBSim or point mass) on MAVLink 2"),
    "agent": ("rdv.agent.cli", "agent process(es): beacons, neighbour table, guidance, command"),
    "world": ("rdv.world.cli", "world process: bodies, sim clock, odometry, metrics"),
    "up": ("rdv.deploy.up", "launch a scenario: world + one process per agent, until convergence"),
    "netem": ("rdv.deploy.netem", "change the swarm's network impairment at run time"),
    "status": ("rdv.deploy.status", "list a running swarm's alive agents and their tables"),
    "monitor": ("rdv.monitor.node", "watch a swarm in Rerun (live viewer, or a .rrd recording)"),
    "router": ("rdv.deploy.router", "run a Zenoh router (for agents on several hosts)"),
    "pki": ("rdv.deploy.pki", "certificates for a swarm on several hosts (CA, one per process)"),
}


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(selected: str | None) -> argparse.ArgumentParser:
    parser = OneLineParser(prog="rdv", description="nn-rendezvous: nearest-neighbour "
                           "priority rendezvous for sparsely connected mobile agents")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(selected if selected in COMMANDS else None)
    args = parser.parse_args(argv)
    module = importlib.import_module(COMMANDS[args.command][0])
    try:
        return int(module.main(args) or 0)
    except ConfigError as err:
        print(f"rdv {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rdv {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
