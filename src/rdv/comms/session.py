"""The one module that talks to Zenoh: shared command-line flags, config, and a small bus.

Every process takes the same options::

    --mode {peer,client,router}   Zenoh mode (default: client of a router when secure, else peer)
    --connect ENDPOINT ...        endpoints to connect to, e.g. tls/192.168.1.10:7447
    --listen ENDPOINT ...         endpoints to listen on, e.g. tls/127.0.0.1:7447
    --no-multicast                turn multicast scouting off (use explicit endpoints)
    --pki DIR | --cert F --key F --ca F    its credentials (rdv.comms.security)
    --insecure                    plain tcp, no authentication, no access control

A secure session (the default) speaks only TLS with mutual authentication: its endpoints
are ``tls/``, it presents its certificate and accepts only peers whose certificate the
swarm's CA signed. With no credential flags a process joins the local ``rdv up`` of its
swarm, if one runs (its credentials and hub endpoint, rdv.comms.security.local_run_dir).

:class:`Bus` wraps one Zenoh session so that callers see only ``str`` keys and ``bytes``
payloads: Zenoh types never leave this module. Subscriber callbacks run on Zenoh's
threads holding the GIL; keep them short (the processes only enqueue).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from rdv.comms import keys
from rdv.comms.config import ConfigError
from rdv.comms.identity import Identity
from rdv.comms.security import (
    Security,
    hub_refusal,
    local_run_dir,
    read_hub,
    resolve_security,
    tls_config,
    tls_refusal,
)

__all__ = ["CONTROL", "DATA", "MODES", "Bus", "Publisher", "Pull", "SessionOptions", "Traffic",
           "add_security_arguments", "add_session_arguments", "build_config", "check_endpoints",
           "check_listen_free", "enable_zenoh_log", "endpoints_are_loopback", "free_tcp_port",
           "hub_refusal", "identity_of", "loopback_endpoint", "options_from_args", "split_endpoint",
           "tls_refusal"]

MODES = ("peer", "client", "router")

# Zenoh's own threads: by default five tokio runtimes (rx with 2 workers, tx, net, acc,
# app), six threads per process. Ours each carry one small session, and a machine runs
# dozens of them, so all Zenoh work goes to one runtime with one worker: fewer thread
# wake-ups and context switches per message, and less memory. On the project's 2-core
# machine this cut the CPU of 30 agent processes by about a third (bench_runtime). Set
# ZENOH_RUNTIME yourself (RON, see the zenoh-runtime crate) to override it. A router
# keeps Zenoh's default runtimes: it carries every link of a star, and with one worker
# its fan-out queued behind itself (agents then got odometry late and acted at 6 Hz).
ZENOH_RUNTIME = ("(rx: (handover: app), acc: (handover: app), tx: (handover: app), "
                 "net: (handover: app), app: (worker_threads: 1))")

# Traffic classes, by Zenoh priority. Zenoh gives every link one transmit queue per
# priority, two batches deep (transport/link/tx/queue/size), and a put that finds its
# queue full for 1 ms is dropped (congestion control "drop", the default). An express
# message has a batch to itself, so when a process's Zenoh thread is late three express
# puts on one link lose the third. At 50 agent processes on 2 cores, with odometry and
# beacons express and at one priority, about a tenth of the world's odometry was lost
# this way and as much again arrived behind a newer one; each cost its agent a control
# period (the median agent acted at 7 of its 10 Hz; bench_runtime). So nothing is
# express: a put joins the batch being filled, which leaves at once on an idle link and
# with the other waiting messages on a busy one. And the control loop (odometry,
# commands) and the control plane (clock, netem) travel in a queue of their own, above
# the beacons: they are few, so the beacon flood (N − 1 per agent per period) cannot
# fill their queue, and they leave ahead of any beacon still queued (not of bytes
# already in the socket). Everything else (beacons, links, statuses, metrics) is DATA.
Traffic = Literal["control", "data"]
CONTROL: Traffic = "control"
DATA: Traffic = "data"
_PRIORITY = {CONTROL: "INTERACTIVE_HIGH", DATA: "DATA"}
log = logging.getLogger("rdv.session")


@dataclass(frozen=True)
class SessionOptions:
    """How one process joins the Zenoh network."""

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast: bool = True
    security: Security | None = None      # None: --insecure (plain tcp)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError("--mode", f"must be one of {', '.join(MODES)}, got {self.mode!r}")
        check_endpoints("--connect", self.connect, secure=self.security is not None)
        check_endpoints("--listen", self.listen, secure=self.security is not None)
        if self.security is not None and self.mode == "peer":
            # A peer may be linked directly to other peers (gossip tells it where they
            # listen), and that traffic never passes the router's access control.
            raise ConfigError("--mode", "a secure process is a client of the swarm's router "
                              "(a peer could be linked to others around the router's access "
                              "control); use --mode client, or --insecure")
        if self.mode == "client" and not self.connect and not self.multicast:
            raise ConfigError("--connect", "client mode with --no-multicast needs a --connect "
                              "endpoint (a router or peer to join)")

    @property
    def link_protocol(self) -> str:
        """The one link protocol of this session: ``tls``, or ``tcp`` when insecure."""
        return "tcp" if self.security is None else "tls"

    def endpoint(self, host: str, port: int) -> str:
        return f"{self.link_protocol}/{host}:{port}"

    def to_args(self, pki_dir: Path | None = None) -> list[str]:
        """The command-line flags that reproduce these options for a child process, which
        takes its own credentials from ``pki_dir`` (given when secure)."""
        out = ["--mode", self.mode]
        if self.connect:
            out += ["--connect", *self.connect]
        if self.listen:
            out += ["--listen", *self.listen]
        if not self.multicast:
            out.append("--no-multicast")
        if self.security is None:
            out.append("--insecure")
        elif pki_dir is not None:
            out += ["--pki", str(pki_dir)]
        else:
            raise ValueError("a secure child needs the PKI directory of its credentials")
        return out


def check_endpoints(flag: str, endpoints: Sequence[str], *, secure: bool) -> None:
    """ConfigError(flag) unless every endpoint looks like PROTO/ADDRESS with the session's
    one link protocol: ``tls`` when secure, ``tcp`` (or another plain one) when not."""
    link = "tls" if secure else "tcp"
    for ep in endpoints:
        proto, sep, addr = ep.partition("/")
        if not sep or not proto or not addr:
            raise ConfigError(flag, f"endpoint must look like {link}/HOST:PORT, got {ep!r}")
        if secure and proto != "tls":
            raise ConfigError(flag, f"a secure session speaks only TLS: use tls/{addr} (or "
                              f"--insecure), not {ep!r}")
        if not secure and proto == "tls":
            raise ConfigError(flag, f"{ep!r} needs credentials (--pki DIR or "
                              "--cert/--key/--ca); --insecure speaks tcp/")


def add_session_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the Zenoh and security flags (see the module docstring) to ``parser``."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--mode", choices=MODES, default=None,
                   help="Zenoh mode (default: client of a router when secure, peer with "
                        "--insecure)")
    g.add_argument("--connect", nargs="+", action="extend", default=[], metavar="ENDPOINT",
                   help="endpoints to connect to, e.g. tls/10.0.0.1:7447")
    g.add_argument("--listen", nargs="+", action="extend", default=[], metavar="ENDPOINT",
                   help="endpoints to listen on, e.g. tls/0.0.0.0:7447")
    g.add_argument("--no-multicast", action="store_true",
                   help="disable multicast scouting (then use --connect/--listen)")
    add_security_arguments(parser)


def add_security_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --pki, --cert/--key/--ca and --insecure to ``parser``."""
    s = parser.add_argument_group("security (default: mutual TLS with the swarm's CA)")
    s.add_argument("--pki", type=Path, default=None, metavar="DIR",
                   help="a PKI directory (rdv pki) holding this process's certificate")
    s.add_argument("--cert", type=Path, default=None, metavar="FILE",
                   help="this process's certificate (PEM); with --key and --ca")
    s.add_argument("--key", type=Path, default=None, metavar="FILE", help="its private key")
    s.add_argument("--ca", type=Path, default=None, metavar="FILE",
                   help="the swarm CA's certificate")
    s.add_argument("--insecure", action="store_true",
                   help="no TLS, no authentication, no access control (plain tcp)")


def identity_of(role: str, swarm: str, agent_ids: Sequence[int] = ()) -> Identity:
    """The identity of a process (ConfigError naming --swarm or --id when it cannot be)."""
    try:
        keys.check_swarm(swarm)
    except ValueError as err:
        raise ConfigError("--swarm", str(err)) from None
    try:
        return Identity(swarm, role, tuple(sorted(agent_ids)))
    except ValueError as err:
        raise ConfigError("--id", str(err)) from None


def options_from_args(args: argparse.Namespace, identity: Identity | None = None, *,
                      reader: bool = False) -> SessionOptions:
    """The session options of a process that is ``identity`` (a ``reader`` only subscribes
    and may use any certificate of its swarm), from the flags of add_session_arguments.

    With no credential flags and no --connect, a process joins its swarm's local run: it
    takes its credentials there and becomes a client of that run's hub."""
    swarm = getattr(args, "swarm", None) if identity is None else identity.swarm
    security = resolve_security(swarm=swarm, identity=identity, insecure=args.insecure,
                                pki_dir=args.pki, cert=args.cert, key=args.key, ca=args.ca,
                                reader=reader)
    mode, connect, multicast = args.mode, tuple(args.connect), not args.no_multicast
    uses_local_run = (security is not None and swarm is not None and args.pki is None
                      and args.cert is None)
    if uses_local_run and not connect:
        hub = read_hub(local_run_dir(swarm))
        if hub:
            connect, multicast = hub, False
    if mode is None:
        mode = "peer" if security is None else "client"
    return SessionOptions(mode=mode, connect=connect, listen=tuple(args.listen),
                          multicast=multicast, security=security)


def enable_zenoh_log(fallback: str = "warn") -> None:
    """Zenoh's own log (Rust, on stderr): ``RUST_LOG`` when set, else ``fallback`` (an
    EnvFilter, e.g. ``"zenoh_link_tls::unicast=debug,warn"``). A router logs refused TLS
    handshakes at WARN and, at DEBUG for zenoh_link_tls, the common name of every
    certificate it admits."""
    import zenoh

    zenoh.init_log_from_env_or(fallback)


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to port 0 and read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int, protocol: str = "tcp") -> str:
    return f"{protocol}/127.0.0.1:{port}"


def build_config(opts: SessionOptions) -> Any:
    """The zenoh.Config for ``opts``."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(opts.mode))
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(opts.connect)))
    if opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(opts.listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(opts.multicast))
    sec = opts.security
    if sec is not None:
        # Only TLS links, in both directions: without this a peer also listens on plain
        # tcp/[::]:0 by default, and others that learn that locator (gossip, scouting)
        # would reach it around the TLS and the router's access control.
        conf.insert_json5("transport/link/protocols", json.dumps(["tls"]))
        conf.insert_json5("transport/link/tls",
                          json.dumps(tls_config(sec, listening=bool(opts.listen))))
        if sec.access_control is not None:
            conf.insert_json5("access_control", json.dumps(dict(sec.access_control)))
    return conf


class Publisher:
    """A declared publisher: ``put(payload: bytes)``."""

    __slots__ = ("_pub", "key")

    def __init__(self, pub: Any, key: str) -> None:
        self._pub = pub
        self.key = key

    def put(self, payload: bytes) -> None:
        self._pub.put(payload)

    def undeclare(self) -> None:
        try:
            self._pub.undeclare()
        except Exception:  # already closed with the session
            pass


class Pull:
    """A pull subscription (:meth:`Bus.subscribe_newest`): ``drain()`` → [(key, bytes)]."""

    __slots__ = ("_sub",)

    def __init__(self, sub: Any) -> None:
        self._sub = sub

    def drain(self, max_count: int = 1 << 20) -> list[tuple[str, bytes]]:
        """The buffered samples, oldest first (at most ``max_count``), without blocking."""
        out = []
        recv = self._sub.try_recv
        while len(out) < max_count:
            sample = recv()
            if sample is None:
                break
            out.append((str(sample.key_expr), sample.payload.to_bytes()))
        return out


def _safe(fn: Callable[..., None], what: str) -> Callable[..., None]:
    def wrapped(*a: Any) -> None:
        try:
            fn(*a)
        except Exception:  # never let an exception unwind into Zenoh's thread
            log.exception("callback for %s failed", what)
    return wrapped


class Bus:
    """One Zenoh session, with str keys and bytes payloads.

    Client mode retries opening until ``open_timeout_s`` (a router that is still
    starting); peer mode opens at once and keeps trying its --connect endpoints.
    """

    def __init__(self, opts: SessionOptions, open_timeout_s: float = 30.0) -> None:
        # Read by Zenoh once, when the process first uses it.
        if opts.mode != "router":
            os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)
        elif os.environ.get("ZENOH_RUNTIME") == ZENOH_RUNTIME:
            del os.environ["ZENOH_RUNTIME"]     # inherited from a launcher: see ZENOH_RUNTIME
        import zenoh

        self._zenoh = zenoh
        self.options = opts
        deadline = time.monotonic() + open_timeout_s
        delay = 0.05
        while True:
            try:
                self.session = zenoh.open(build_config(opts))
                break
            except zenoh.ZError as err:
                # Only a client has something to wait for (its router); a peer or a
                # router that cannot open (say, its --listen port is taken) fails now.
                if opts.mode != "client" or time.monotonic() + delay > deadline:
                    why = str(err).split("  at /")[0]      # not Zenoh's Rust location
                    if opts.security is not None and opts.mode == "client":
                        why += (" (no router there, or its certificate is not a server "
                                "certificate of the swarm's CA)")
                    raise ConnectionError(f"cannot open a Zenoh session ({opts.mode}, "
                                          f"connect {list(opts.connect)}): {why}") from None
                time.sleep(delay)   # retry back-off while the router starts, not a sync
                delay = min(1.0, delay * 2)
        self._declared: list[Any] = []
        if opts.security is not None and opts.mode == "client":
            self._insist_on_the_router(opts.security.identity.swarm)

    def _insist_on_the_router(self, swarm: str) -> None:
        """A secure client's hub is the swarm's router, by the common name of the
        certificate it presented (Zenoh's ``Link.auth_identifier``), not just any server
        certificate of the CA. Its TLS already refused a certificate without serverAuth
        or without the host it connected to (rdv.comms.pki); this refuses a server
        certificate of another role, say an agent's from an older CA. Checked before
        anything is declared (ConnectionError), and on every later link (a reconnection):
        the process is then stopped as by SIGTERM, its next step, before it trusts more."""
        want = Identity(swarm, "router").common_name
        wrong = [link for link in self.session.info.links() if link.auth_identifier != want]
        if wrong:
            self.session.close()
            raise ConnectionError(hub_refusal(wrong[0].dst, wrong[0].auth_identifier, want))

        def on_link(zid: str, common_name: str | None, opened: bool) -> None:
            if opened and common_name != want:
                log.error("%s: stopping", hub_refusal(f"zid {zid}", common_name, want))
                os.kill(os.getpid(), signal.SIGTERM)

        self.subscribe_links(on_link)

    # -- publishing
    def _priority(self, traffic: Traffic) -> Any:
        try:
            return getattr(self._zenoh.Priority, _PRIORITY[traffic])
        except KeyError:
            raise ValueError(f"traffic class must be one of {sorted(_PRIORITY)}, "
                             f"got {traffic!r}") from None

    def publisher(self, key: str, traffic: Traffic = DATA) -> Publisher:
        """A publisher on ``key`` in traffic class ``traffic`` (CONTROL or DATA)."""
        pub = self.session.declare_publisher(key, priority=self._priority(traffic),
                                             express=False)
        self._declared.append(pub)
        return Publisher(pub, key)

    def put(self, key: str, payload: bytes, traffic: Traffic = DATA) -> None:
        self.session.put(key, payload, priority=self._priority(traffic), express=False)

    # -- subscribing
    def _handler(self, fn: Callable[[Any], None]) -> Any:
        """``fn`` run on the Zenoh thread that received the sample (``indirect=False``).

        zenoh-python's default runs each subscriber's callbacks on a Python thread of
        its own, fed through a channel: one more thread wake-up per sample, and one more
        thread per subscriber (an agent process with 100 agents has 100 odometry
        subscribers). Our callbacks are short (they enqueue, or decode and store under a
        lock never held across a Zenoh call), so running them in place is safe and
        measurably cheaper (see ``bench/bench_runtime.py``). Zenoh's own calls release
        the GIL while they wait, so a callback waiting for the GIL cannot deadlock them.
        A callback must never block for long: it holds up that Zenoh thread.
        """
        try:
            return self._zenoh.handlers.Callback(fn, indirect=False)
        except TypeError:   # a zenoh-python without the (unstable) option
            return fn

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> Any:
        """Call ``callback(key, payload)`` for each sample on ``key`` (may be a wildcard)."""
        cb = _safe(callback, key)

        def on_sample(sample: Any) -> None:
            cb(str(sample.key_expr), sample.payload.to_bytes())

        sub = self.session.declare_subscriber(key, self._handler(on_sample))
        self._declared.append(sub)
        return sub

    def subscribe_newest(self, key: str, capacity: int) -> Pull:
        """Samples on ``key`` buffered inside Zenoh, the newest ``capacity`` kept (older
        ones dropped), for a caller that pulls them (:meth:`Pull.drain`) once per period.

        No Python runs on Zenoh's threads for these samples: for high-rate keys read in
        batches (an agent's beacons, drained every few ms) or of which an observer needs
        only the latest (the monitor's beacons, links, commands). If nobody drains for
        longer than ``capacity`` samples take to arrive, the oldest are dropped; Zenoh
        does not count them (agents see them as gaps in the senders' sequence numbers).
        """
        sub = self.session.declare_subscriber(key, self._zenoh.handlers.RingChannel(capacity))
        self._declared.append(sub)
        return Pull(sub)

    def subscribe_liveliness(self, key: str, callback: Callable[[str, bool], None],
                             history: bool = True) -> Any:
        """Call ``callback(key, alive)`` as tokens matching ``key`` appear and vanish.

        With ``history`` the tokens already present are reported first.
        """
        cb = _safe(callback, key)
        put = self._zenoh.SampleKind.PUT

        def on_sample(sample: Any) -> None:
            cb(str(sample.key_expr), sample.kind == put)

        sub = self.session.liveliness().declare_subscriber(key, self._handler(on_sample),
                                                           history=history)
        self._declared.append(sub)
        return sub

    def declare_token(self, key: str) -> Any:
        token = self.session.liveliness().declare_token(key)
        self._declared.append(token)
        return token

    def alive_tokens(self, key: str, timeout_s: float = 2.0) -> list[str]:
        """Keys of the liveliness tokens matching ``key`` now (a liveliness query)."""
        out = []
        for reply in self.session.liveliness().get(key, timeout=timeout_s):
            ok = getattr(reply, "ok", None)
            if ok is not None:
                out.append(str(ok.key_expr))
        return sorted(out)

    # -- info and teardown
    def peer_count(self) -> int:
        """Peers and routers this session has a transport to (clients are not counted)."""
        info = self.session.info
        return len(info.peers_zid()) + len(info.routers_zid())

    def session_count(self) -> int:
        """Sessions of any mode (clients too) this session has a transport to."""
        try:
            return len(list(self.session.info.transports()))
        except AttributeError:      # a zenoh-python without the (unstable) transports()
            return self.peer_count()

    def subscribe_sessions(self, callback: Callable[[str, bool], None]) -> Any:
        """Call ``callback(zid, opened)`` as transports to other sessions (clients, peers,
        routers) open and close; those open now are reported first. Zenoh's transport
        events (``info.declare_transport_events_listener``)."""
        cb = _safe(callback, "transport events")
        put = self._zenoh.SampleKind.PUT

        def on_event(ev: Any) -> None:
            cb(str(ev.transport.zid), ev.kind == put)

        listener = self.session.info.declare_transport_events_listener(
            self._handler(on_event), history=True)
        self._declared.append(listener)
        return listener

    def subscribe_links(self, callback: Callable[[str, str | None, bool], None]) -> Any:
        """Call ``callback(zid, common_name, opened)`` as links to other sessions open and
        close (those open now first): the remote session's zid and the common name of
        the certificate it presented (None over plain tcp). Zenoh's link events."""
        cb = _safe(callback, "link events")
        put = self._zenoh.SampleKind.PUT

        def on_event(ev: Any) -> None:
            cb(str(ev.link.zid), ev.link.auth_identifier, ev.kind == put)

        listener = self.session.info.declare_link_events_listener(
            self._handler(on_event), history=True)
        self._declared.append(listener)
        return listener

    def zid(self) -> str:
        return str(self.session.info.zid())

    def undeclare(self, entity: Any) -> None:
        try:
            entity.undeclare()
        except Exception:
            pass

    def close(self, linger_s: float = 0.0) -> None:
        """Undeclare everything and close the session.

        ``linger_s``: first give the transport that long to send what was just put.
        Zenoh has no flush, and a session closed right after a put can drop it with the
        link (seen for an agent's final status through a router, about 1 stop in 30).
        """
        if linger_s > 0.0:
            time.sleep(linger_s)
        for entity in reversed(self._declared):
            self.undeclare(entity)
        self._declared.clear()
        try:
            self.session.close()
        except Exception:
            pass

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def split_endpoint(ep: str) -> tuple[str, str, str]:
    """``"tcp/[::1]:7447"`` → ("tcp", "::1", "7447"); the port is "" when there is none."""
    proto, _, addr = ep.partition("/")
    host, sep, port = addr.rpartition(":")
    if not sep:
        host, port = addr, ""
    return proto, host.strip("[]"), port


def endpoints_are_loopback(endpoints: Sequence[str]) -> bool:
    """True if every endpoint's host is 127.x.y.z, ::1 or localhost."""
    for ep in endpoints:
        host = split_endpoint(ep)[1]
        if not (host.startswith("127.") or host in ("::1", "localhost")):
            return False
    return True


def check_listen_free(endpoints: Sequence[str]) -> None:
    """ConfigError(--listen) if a tcp endpoint's address is taken (or not ours to bind),
    so a launcher can say so before it starts anything."""
    for ep in endpoints:
        proto, host, port = split_endpoint(ep)
        if proto not in ("tcp", "tls") or not port.isdigit() or int(port) == 0:
            continue
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, int(port)))
            except OSError as err:
                raise ConfigError("--listen", f"cannot listen on {ep}: {err.strerror or err}"
                                  ) from None
