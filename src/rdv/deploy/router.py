"""``rdv router [--listen ENDPOINT ...] [--connect ENDPOINT ...] [--no-multicast]``

A Zenoh router in a Python session (router mode), for agents on several hosts: every
process of the swarm ``--connect``s to it (peers or clients) and it routes between them.
It runs until Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import queue

from rdv.comms.config import ConfigError
from rdv.comms.proc import (
    configure_logging,
    install_stop_signals,
    parent_alive,
    parent_pid_from_env,
)
from rdv.comms.session import Bus, SessionOptions

__all__ = ["DEFAULT_LISTEN", "add_arguments", "main"]

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"
log = logging.getLogger("rdv.router")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", nargs="+", action="extend", default=[], metavar="ENDPOINT",
                   help=f"endpoints to listen on (default {DEFAULT_LISTEN})")
    p.add_argument("--connect", nargs="+", action="extend", default=[], metavar="ENDPOINT",
                   help="other routers to connect to")
    p.add_argument("--no-multicast", action="store_true", help="disable multicast scouting")


def main(args: argparse.Namespace) -> int:
    opts = SessionOptions(mode="router", connect=tuple(args.connect),
                          listen=tuple(args.listen) or (DEFAULT_LISTEN,),
                          multicast=not args.no_multicast)
    configure_logging("INFO")
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    install_stop_signals(inbox, 0)
    try:
        bus = Bus(opts)
    except ConnectionError as err:
        raise ConfigError("--listen", str(err)) from None
    parent = parent_pid_from_env()
    try:
        log.info("router up: zid %s, listening on %s%s", bus.zid(), ", ".join(opts.listen),
                 f", connected to {', '.join(opts.connect)}" if opts.connect else "")
        print("router ready", flush=True)
        last = -1
        while True:
            try:
                inbox.get(timeout=5.0)
                break
            except queue.Empty:
                pass
            if not parent_alive(parent):
                break
            n = bus.peer_count()
            if n != last:
                log.info("%d sessions connected", n)
                last = n
    finally:
        bus.close()
    log.info("router stopped")
    return 0
