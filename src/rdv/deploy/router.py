"""``rdv router``: a Zenoh router, the meeting point of a swarm's processes.

    rdv router --swarm S --pki DIR --scenario ten --listen tls/0.0.0.0:7447
    rdv router --insecure --listen tcp/127.0.0.1:7447

Every process of the swarm connects to it (as a client, or a peer) and it routes between
them. Secure (the default), it speaks only mutual TLS with the swarm's CA and enforces
the swarm's access control (:mod:`rdv.comms.acl`): each agent of the scenario writes
only its own keys (``--agent-group 5-9`` for a process that carries agents 5-9 on one
certificate), the world its own, the operator only netem, and the rest only read.
``--insecure`` (plain tcp, no authentication, no access control) listens on loopback
unless told otherwise; given a non-loopback ``--listen`` too (two explicit choices) it
does listen there, and says in a warning line that anyone who reaches the port can then
be any agent, the world or the operator.
Zenoh's own warnings go to stderr (a refused TLS handshake is one); ``--log-level DEBUG``
adds the common name of every certificate admitted. Messages the access control denies
are dropped before any process sees them; Zenoh reports them only at TRACE
(``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace``, one line per
message).
It logs how many sessions (clients, peers, other routers) are connected whenever that
changes, from Zenoh's transport events, one line per burst (``--log-level DEBUG``: each
session's zid as it opens and closes). Secure, it also says who speaks with two voices:
the agents whose certificate two or more sessions present, on ``router/voices``
(:mod:`rdv.deploy.router_voices`), and as a warning.

It runs until Ctrl-C / SIGTERM (or the death of the ``rdv up`` that started it).
"""

from __future__ import annotations

import argparse
import logging
import threading
from collections import Counter
from collections.abc import Callable

from rdv.comms import keys
from rdv.comms.acl import access_control
from rdv.comms.config import ConfigError
from rdv.comms.inbox import Inbox
from rdv.comms.proc import parent_pid_from_env
from rdv.comms.security import Security, resolve_security
from rdv.comms.session import (
    Bus,
    SessionOptions,
    add_security_arguments,
    enable_zenoh_log,
    endpoints_are_loopback,
    identity_of,
    loopback_endpoint,
    tls_refusal,
)
from rdv.deploy.router_voices import RouterVoices

__all__ = ["DEFAULT_LISTEN_HOST", "LOG_LEVEL", "TlsRefusals", "add_arguments", "main"]

LOG_LEVEL = "INFO"

DEFAULT_LISTEN_HOST = "0.0.0.0"
DEFAULT_PORT = 7447
log = logging.getLogger("rdv.router")


class TlsRefusals:
    """The TLS handshakes a router refused, by reason (:func:`rdv.comms.session.tls_refusal`),
    counted from the lines of its log as a launcher forwards them to ``sink``: a sink for
    :class:`rdv.deploy.supervisor.Supervisor` (called from its reader threads). Zenoh
    drops these sessions before any process of the swarm hears them, so the router's log
    is the only place they show."""

    def __init__(self, sink: Callable[[str], None]) -> None:
        self._sink = sink
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()

    def __call__(self, line: str) -> None:
        self.count(line)
        self._sink(line)

    def count(self, line: str) -> None:
        """Count ``line`` if it says a handshake was refused (without forwarding it)."""
        if (reason := tls_refusal(line)) is not None:
            with self._lock:
                self._counts[reason] += 1

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--swarm", default=None, help="the swarm it serves (needed when secure)")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="the swarm's scenario: its agents get write access to their keys")
    p.add_argument("--agent-group", nargs="+", action="extend", default=[], metavar="IDS",
                   help="agents that share one process and certificate, e.g. 5-9")
    p.add_argument("--listen", nargs="+", action="extend", default=[], metavar="ENDPOINT",
                   help=f"endpoints to listen on (default tls/{DEFAULT_LISTEN_HOST}:"
                        f"{DEFAULT_PORT}; with --insecure tcp/127.0.0.1:{DEFAULT_PORT}, and a "
                        "non-loopback one only if given here)")
    p.add_argument("--connect", nargs="+", action="extend", default=[], metavar="ENDPOINT",
                   help="other routers to connect to")
    p.add_argument("--no-multicast", action="store_true", help="disable multicast scouting")
    add_security_arguments(p)


def agent_groups(scenario_ids: tuple[int, ...], group_texts: list[str]
                 ) -> list[tuple[int, ...]]:
    """The certificates' agent groups: each ``--agent-group`` text, then every other id of
    the scenario alone. ConfigError if an id is in two groups."""
    groups: list[tuple[int, ...]] = []
    seen: set[int] = set()
    for text in group_texts:
        try:
            ids = keys.parse_ids(text)
        except ValueError as err:
            raise ConfigError("--agent-group", str(err)) from None
        if seen & set(ids):
            raise ConfigError("--agent-group", f"agent {min(seen & set(ids))} is in two groups")
        seen |= set(ids)
        groups.append(tuple(sorted(ids)))
    return groups + [(i,) for i in scenario_ids if i not in seen]


def options_from_args(args: argparse.Namespace) -> SessionOptions:
    listen = tuple(args.listen)
    if args.insecure:
        resolve_security(swarm=args.swarm, identity=None, insecure=True, pki_dir=args.pki,
                         cert=args.cert, key=args.key, ca=args.ca)
        return SessionOptions(mode="router", connect=tuple(args.connect),
                              listen=listen or (loopback_endpoint(DEFAULT_PORT, "tcp"),),
                              multicast=not args.no_multicast)
    if args.swarm is None:
        raise ConfigError("--swarm", "a secure router serves one swarm: give --swarm (or "
                          "--insecure)")
    identity = identity_of("router", args.swarm)
    scenario_ids: tuple[int, ...] = ()
    if args.scenario is not None:
        from rdv.scenario import load_scenario

        scenario_ids = load_scenario(args.scenario).ids
    elif not args.agent_group:
        log.warning("no --scenario or --agent-group: no agent may write to swarm %r",
                    args.swarm)
    sec = resolve_security(swarm=args.swarm, identity=identity, insecure=False,
                           pki_dir=args.pki, cert=args.cert, key=args.key, ca=args.ca)
    assert sec is not None
    acl = access_control(args.swarm, agent_groups(scenario_ids, args.agent_group))
    sec = Security(credentials=sec.credentials, identity=sec.identity, access_control=acl)
    return SessionOptions(mode="router", connect=tuple(args.connect),
                          listen=listen or (f"tls/{DEFAULT_LISTEN_HOST}:{DEFAULT_PORT}",),
                          multicast=not args.no_multicast, security=sec)


def _count_sessions(bus: Bus, inbox: Inbox, quiet_s: float = 0.5,
                    tick: Callable[[], None] = lambda: None) -> None:
    """Until stopped: log how many sessions are connected each time that changes (Zenoh's
    transport events, through the inbox), once per burst of events (a swarm joining at
    once is one line, after ``quiet_s`` without another), each session at DEBUG; and
    call ``tick`` at least once per second."""
    sessions: set[str] = set()
    last = -1

    def on_session(zid: str, opened: bool) -> None:
        if opened:
            sessions.add(zid)
        else:
            sessions.discard(zid)
        log.debug("session %s %s (%d connected)", zid, "opened" if opened else "closed",
                  len(sessions))

    bus.subscribe_sessions(inbox.raw(on_session))
    while not inbox.stopped:
        # idle, the drain still wakes every second (to tick, and to see if the launcher
        # is gone)
        handled = inbox.drain(timeout_s=quiet_s if len(sessions) != last else 1.0)
        tick()
        if handled:
            continue                 # more may follow: wait for a quiet moment
        if len(sessions) != last:
            last = len(sessions)
            log.info("%d session%s connected", last, "" if last == 1 else "s")


def main(args: argparse.Namespace) -> int:
    opts = options_from_args(args)
    if opts.security is None and not endpoints_are_loopback(opts.listen):
        log.warning("INSECURE ON THE NETWORK (--insecure --listen %s): anyone who reaches "
                    "this port can join as any agent, the world or the operator and steer "
                    "the swarm; use rdv pki and TLS on a shared network",
                    ", ".join(opts.listen))
    # Zenoh's warnings (a refused TLS handshake: no certificate, another CA's, plain tcp);
    # at DEBUG also the common name of every certificate admitted (an audit trail).
    enable_zenoh_log("zenoh_link_tls::unicast=debug,warn" if args.log_level == "DEBUG"
                     else "warn")
    if opts.security is None:
        log.warning("INSECURE: no TLS, no authentication, no access control")
    inbox = Inbox(parent_pid_from_env())
    try:
        bus = Bus(opts)
    except ConnectionError as err:
        raise ConfigError("--listen", str(err)) from None
    try:
        what = (f"swarm {args.swarm!r}, mutual TLS and access control" if opts.security
                else "insecure")
        log.info("router up (%s): zid %s, listening on %s%s", what, bus.zid(),
                 ", ".join(opts.listen),
                 f", connected to {', '.join(opts.connect)}" if opts.connect else "")
        print("router ready", flush=True)
        voices = RouterVoices(bus, args.swarm, inbox) if opts.security is not None else None
        _count_sessions(bus, inbox, tick=voices.tick if voices is not None else lambda: None)
    finally:
        bus.close()
    log.info("router stopped")
    return 0
