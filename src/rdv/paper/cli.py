"""``rdv paper [NAME ...]``: run the registered experiments and write the report."""

from __future__ import annotations

import argparse
from pathlib import Path

from rdv.comms.config import ConfigError
from rdv.paper.framework import write_report
from rdv.paper.registry import EXPERIMENTS, PREAMBLE

__all__ = ["add_arguments", "main"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("names", nargs="*", metavar="NAME",
                   help=f"experiments to run (default: all, in this order): "
                        f"{' '.join(EXPERIMENTS)}")
    p.add_argument("--out", type=Path, default=Path("out/paper"), metavar="DIR")
    p.add_argument("--quick", action="store_true",
                   help="a reduced version of everything (under a minute)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress on stderr (which experiment, which run of how many)")
    p.add_argument("--list", action="store_true", help="list the experiments and exit")
    p.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="also write the runs behind the figures as Rerun recordings, "
                        "FILE.<experiment>-<k>.rrd")


def main(args: argparse.Namespace) -> int:
    if args.list:
        for name, exp in EXPERIMENTS.items():
            print(f"{name:10s} {exp.title}")
        return 0
    unknown = [n for n in args.names if n not in EXPERIMENTS]
    if unknown:
        raise ConfigError("NAME", f"unknown experiment(s) {', '.join(unknown)}; "
                          f"choose from {', '.join(EXPERIMENTS)}")
    if args.rrd is not None and args.rrd.suffix != ".rrd":
        raise ConfigError("--rrd", f"the recording file must end in .rrd, got {args.rrd}")
    names = args.names or list(EXPERIMENTS)
    path = write_report([EXPERIMENTS[n] for n in names], args.out, args.quick,
                        preamble=PREAMBLE, progress=not args.no_progress, rrd=args.rrd)
    print(f"report: {path}")
    return 0
