"""``rdv paper [NAME ...]``: the shell around :func:`rdv.api.reproduce_paper`."""

from __future__ import annotations

import argparse
from pathlib import Path

from rdv import api
from rdv.paper.registry import EXPERIMENTS

__all__ = ["add_arguments", "main"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("names", nargs="*", metavar="NAME",
                   help=f"experiments to run (default: all, in this order): "
                        f"{' '.join(EXPERIMENTS)}")
    p.add_argument("--out", type=Path, default=Path("out/paper"), metavar="DIR",
                   help="the report's directory (made if missing; default out/paper)")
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
    path = api.reproduce_paper(args.names, args.out, quick=args.quick,
                               progress=not (args.no_progress or args.quiet), rrd=args.rrd)
    print(f"report: {path}")
    return 0
