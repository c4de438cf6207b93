"""The ``rdv`` command: one console script, one subcommand per process or tool.

Each subcommand lives in its own module with two functions:

* ``add_arguments(parser)`` declares its flags;
* ``main(args) -> int`` builds the typed config and calls ``run(config)``;

and, optionally, ``LOG_LEVEL``: its default log level (``"WARNING"`` if absent; the
long-running processes say ``"INFO"``).

Each subcommand is imported by an ``import`` statement of its own, inside the function
that loads it (:data:`COMMANDS`), so only the selected one is imported (``rdv sim`` never
pays for importing Zenoh or Rerun) while the wiring stays visible: to a reader, and to
the import rules (``lint-imports``), which place ``rdv.cli`` above every package it
dispatches to. What every command shares is set here, once:

* ``rdv --version``;
* ``-v/--verbose``, ``-q/--quiet`` and ``--log-level`` on every command: the level is
  ``--log-level`` if given, else the command's default moved one step per ``-v``
  (towards DEBUG) or ``-q`` (towards ERROR); logging is configured with it (one-line
  records on stderr) before the command runs, and the command reads it back as
  ``args.log_level`` (``rdv up`` hands it to its children) and ``args.quiet``
  (``-q`` also turns progress output off);
* a :class:`~rdv.comms.config.SettingsWarning` (a setting that makes a run meaningless,
  a run that diverged) is one line, ``rdv <command>: warning: <message>``;
* bad input (argparse errors and :class:`ConfigError`) prints one line per error,
  ``rdv <command>: error: <message>``, and exits with status 2, never a traceback; so
  does a stdout that is closed before the command starts (``rdv sim >&-``), and a
  memory request the machine cannot meet;
* a stdout whose reader goes away (``rdv status --json | head``) ends the command
  quietly with status 1, as CPython's documentation of SIGPIPE recommends (the
  rest of the output goes to /dev/null, so no BrokenPipeError is raised at exit).
"""

from __future__ import annotations

import argparse
import io
import logging
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from types import ModuleType

from rdv.comms.config import ConfigError, SettingsWarning


def _sim() -> ModuleType:
    from rdv.cli import sim
    return sim


def _paper() -> ModuleType:
    from rdv.cli import paper
    return paper


def _scenario() -> ModuleType:
    from rdv.cli import scenario
    return scenario


def _uav_bridge() -> ModuleType:
    from rdv.uav_bridge import cli
    return cli


def _agent() -> ModuleType:
    from rdv.agent import cli
    return cli


def _world() -> ModuleType:
    from rdv.world import cli
    return cli


def _up() -> ModuleType:
    from rdv.deploy import up
    return up


def _netem() -> ModuleType:
    from rdv.deploy import netem
    return netem


def _status() -> ModuleType:
    from rdv.deploy import status
    return status


def _monitor() -> ModuleType:
    from rdv.monitor import node
    return node


def _router() -> ModuleType:
    from rdv.deploy import router
    return router


def _pki() -> ModuleType:
    from rdv.deploy import pki
    return pki


# name -> (the function that imports its module, one-line help)
COMMANDS: dict[str, tuple[Callable[[], ModuleType], str]] = {
    "sim": (_sim, "whole-swarm simulator (one process, all agents)"),
    "paper": (_paper, "reproduce the paper's figures and tables into a report"),
    "scenario": (_scenario, "check a scenario file, or print its JSON Schema"),
    "uav-bridge": (_uav_bridge, "fixed-wing vehicle (JSBSim or point mass) on MAVLink 2"),
    "agent": (_agent, "agent process(es): beacons, neighbour table, guidance, command"),
    "world": (_world, "world process: bodies, sim clock, odometry, metrics"),
    "up": (_up, "launch a scenario: world + one process per agent, until convergence"),
    "netem": (_netem, "change the swarm's network impairment at run time"),
    "status": (_status, "list a running swarm's alive agents and their tables"),
    "monitor": (_monitor, "watch a swarm in Rerun (live viewer, web viewer, recording)"),
    "router": (_router, "run a Zenoh router (for agents on several hosts)"),
    "pki": (_pki, "certificates for a swarm on several hosts (CA, one per process)"),
}

LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
DEFAULT_LEVEL = "WARNING"


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def add_output_arguments(p: argparse.ArgumentParser, default_level: str, *,
                         nested: bool = False) -> None:
    """-v, -q and --log-level. ``nested``: on a sub-subcommand (``rdv pki init``), where
    a flag not given must not reset what the command's own parser already read."""
    keep = argparse.SUPPRESS if nested else None
    g = p.add_argument_group("output")
    g.add_argument("-v", "--verbose", action="count", default=keep if nested else 0,
                   help="more log output (repeat for more: -vv is DEBUG)")
    g.add_argument("-q", "--quiet", action="count", default=keep if nested else 0,
                   help="less output: errors only, no progress")
    g.add_argument("--log-level", type=str.upper, choices=LEVELS, default=keep,
                   help=f"log level (default {default_level}; -v and -q move it)")


def resolve_level(default: str, verbose: int, quiet: int, given: str | None) -> str:
    """The log level: ``given``, else ``default`` moved by ``quiet − verbose`` steps."""
    if given is not None:
        return given
    k = LEVELS.index(default) + quiet - verbose
    return LEVELS[min(max(k, 0), len(LEVELS) - 1)]


def configure_logging(level: str) -> None:
    """One-line log records on stderr, at ``level``."""
    logging.basicConfig(stream=sys.stderr, level=getattr(logging, level),
                        format="%(levelname)s %(name)s: %(message)s", force=True)


def build_parser(selected: str | None) -> argparse.ArgumentParser:
    from rdv import __version__

    parser = OneLineParser(prog="rdv", description="nn-rendezvous: nearest-neighbour "
                           "priority rendezvous for sparsely connected mobile agents")
    parser.add_argument("--version", action="version", version=f"rdv {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name, (load, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            mod = load()
            mod.add_arguments(p)
            level = getattr(mod, "LOG_LEVEL", DEFAULT_LEVEL)
            add_output_arguments(p, level)
            for action in p._actions:                 # sub-subcommands (rdv pki init)
                if isinstance(action, argparse._SubParsersAction):
                    for nested in action.choices.values():
                        add_output_arguments(nested, level, nested=True)
            p.set_defaults(_default_level=level)
    return parser


def _stdout_is_open() -> bool:
    if sys.stdout is None:                  # Python's view of a closed fd 1 at start-up
        return False
    try:
        os.fstat(sys.stdout.fileno())
    except io.UnsupportedOperation:         # a stream without a file (a test's capture)
        return True
    except (OSError, ValueError):
        return False
    return True


def _show_settings_warnings(command: str, level: str) -> None:
    """Print each :class:`SettingsWarning` as one line (none below WARNING: ``-q``); other
    warnings as Python prints them."""
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if not issubclass(category, SettingsWarning):
            shown(message, category, filename, lineno, file, line)
        elif logging.WARNING >= getattr(logging, level):
            print(f"rdv {command}: warning: {message}", file=sys.stderr)

    warnings.showwarning = show


def _print_errors(command: str, err: ConfigError) -> None:
    for line in str(err).splitlines():
        print(f"rdv {command}: error: {line}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(selected if selected in COMMANDS else None)
    args = parser.parse_args(argv)
    command = args.command
    if not _stdout_is_open():
        print(f"rdv {command}: error: stdout is closed: nowhere to write the results",
              file=sys.stderr)
        return 2
    args.log_level = resolve_level(args._default_level, args.verbose, args.quiet,
                                   args.log_level)
    configure_logging(args.log_level)
    _show_settings_warnings(command, args.log_level)
    module = COMMANDS[command][0]()
    try:
        status = int(module.main(args) or 0)
        sys.stdout.flush()                  # inside the try: a closed pipe shows here
        return status
    except ConfigError as err:
        _print_errors(command, err)
        return 2
    except MemoryError:
        print(f"rdv {command}: error: out of memory (the run needs more than this machine "
              "has: fewer agents, or a smaller recording)", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader of stdout went away (| head). Python flushes the standard streams at
        # exit: point stdout at /dev/null first, so that raises nothing.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except ConnectionError as err:          # after BrokenPipeError, one of its kind
        # No session could be opened (a router that is not up, or gone): one line,
        # without the Rust source location Zenoh appends ("  at /root/.cargo/...").
        text = (str(err).splitlines() or [type(err).__name__])[0].split("  at /")[0]
        print(f"rdv {command}: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rdv {command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
