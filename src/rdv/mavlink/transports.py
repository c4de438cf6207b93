"""MAVLink transports: the connection strings, the transport interface, and UDP. No
pymavlink (the endpoint in :mod:`rdv.mavlink.io` decodes what transports carry; the byte
streams, TCP and serial, are :mod:`rdv.mavlink.streams`).

**Connection strings** (:func:`parse_url`), the forms pymavlink and MAVProxy users type:

=================================  ======================================================
``udpin:HOST:PORT``                listen there; answer whoever last sent a good packet
``udp:HOST:PORT``                  pymavlink's alias of ``udpin``
``udpout:HOST:PORT``               send to a peer listening there (as SITL's UDP out)
``tcp:HOST:PORT``                  connect there (SITL's SERIALn ports); reconnects
``tcpin:HOST:PORT``                listen there, one client at a time
``/dev/ttyAMA0``                   a serial port at :data:`DEFAULT_BAUD` (57600)
``/dev/ttyAMA0,921600``            ... at a baud rate, as MAVProxy's ``--master`` writes it
``/dev/ttyAMA0:921600``            ... as MAVProxy also accepts for a serial port
``serial:/dev/ttyAMA0:921600``     ... spelt out (the form :class:`MavlinkUrl` prints)
=================================  ======================================================

A serial device is an absolute path; its baud rate one the kernel's termios names
(:data:`SERIAL_BAUDS`). 57600 is ArduPilot's default for a MAVLink serial port
(``libraries/AP_SerialManager/AP_SerialManager_config.h: AP_SERIALMANAGER_MAVLINK_BAUD``,
4.6.2) and MAVProxy's ``--baudrate``.
``udpin`` and ``tcpin`` take port 0 (the kernel picks one; ``local_address`` says which).
Hosts are names or IPv4 addresses (no colons).

**Datagrams and streams.** UDP carries whole packets; TCP and a serial port carry bytes,
which :class:`rdv.mavlink.framing.StreamFramer` cuts into packets. Every transport's
``receive`` returns ``(bytes, source)`` chunks: datagrams (UDP, each with its sender) or
whole packets (streams, from the live connection).
"""

from __future__ import annotations

import contextlib
import re
import select
import socket
import termios
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DEFAULT_BAUD",
    "SERIAL_BAUDS",
    "SERIAL_EXAMPLE",
    "URL_FORMS",
    "LinkCounters",
    "MavlinkUrl",
    "Transport",
    "UdpTransport",
    "parse_url",
]

DEFAULT_BAUD = 57600
SERIAL_BAUDS = tuple(sorted(int(name[1:]) for name in dir(termios)
                            if re.fullmatch(r"B\d+", name) and int(name[1:]) >= 1200))
SERIAL_EXAMPLE = "/dev/ttyAMA0,921600"
URL_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a "
             f"serial device (/dev/ttyAMA0, {SERIAL_EXAMPLE}, serial:/dev/ttyAMA0:921600)")
_NET_MODES = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp",
              "tcpin": "tcpin"}


@dataclass(slots=True)
class LinkCounters:
    """What the endpoint received and dropped (never raised)."""

    datagrams: int = 0          # UDP datagrams, or packets cut from a byte stream
    bytes_received: int = 0
    messages: int = 0           # MAVLink messages accepted
    bad_data: int = 0           # undecodable runs: bad prefix, bad CRC, bad length, ...
    truncated: int = 0          # a partial packet at a datagram's end or a stream's loss
    unsigned_rejected: int = 0  # unsigned packets refused because signing is on
    bad_signature: int = 0      # signed packets whose signature or timestamp failed
    unknown_messages: int = 0   # well-formed packets of a message id the dialect lacks
    send_errors: int = 0        # sends that failed, or packets a full send buffer shed
    connections: int = 0        # streams: connections made or accepted, ports (re)opened
    connection_losses: int = 0  # streams: connections dropped, ports that failed
    clients_refused: int = 0    # tcpin: newcomers closed while a live client held it
    unencodable: int = 0        # outgoing messages with a field its wire type cannot hold

    @property
    def dropped(self) -> int:
        return (self.bad_data + self.truncated + self.unsigned_rejected + self.bad_signature
                + self.unknown_messages)


@dataclass(frozen=True, slots=True)
class MavlinkUrl:
    mode: str           # "udpin", "udpout", "tcp", "tcpin" or "serial"
    host: str = ""
    port: int = 0
    device: str = ""    # serial
    baud: int = 0       # serial

    @property
    def stream(self) -> bool:
        """A byte stream (TCP, serial), not datagrams."""
        return self.mode in ("tcp", "tcpin", "serial")

    def __str__(self) -> str:
        if self.mode == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.mode}:{self.host}:{self.port}"


def parse_url(url: str) -> MavlinkUrl:
    """A connection string (the module docstring's table) → :class:`MavlinkUrl`.

    Raises ValueError with a one-line message naming the forms expected."""
    text = url.strip()
    if text.startswith("serial:"):
        return _serial_url(text[len("serial:"):], url)
    if text.startswith("/"):
        return _serial_url(text, url)
    mode, sep, rest = text.partition(":")
    if not sep or mode not in _NET_MODES:
        raise ValueError(f"expected {URL_FORMS}; got {url!r}")
    mode = _NET_MODES[mode]
    host, sep, port_s = rest.rpartition(":")
    if not sep or ":" in host:
        raise ValueError(f"expected {mode}:HOST:PORT, got {url!r}")
    if not host:
        raise ValueError(f"missing host in {url!r} (expected {mode}:HOST:PORT)")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"port must be an integer in {url!r}") from None
    listens = mode in ("udpin", "tcpin")
    if not 0 < port < 65536 and not (listens and port == 0):
        raise ValueError(f"port must be in 1..65535 in {url!r}")
    return MavlinkUrl(mode, host, port)


def _serial_url(spec: str, url: str) -> MavlinkUrl:
    """``DEVICE``, ``DEVICE,BAUD`` or ``DEVICE:BAUD`` (the part after ``serial:``)."""
    device, baud_s = spec, ""
    for sep in (",", ":"):
        head, found, tail = spec.rpartition(sep)
        if found and tail.isdigit():
            device, baud_s = head, tail
            break
    if not device.startswith("/") or len(device) < 2 or any(c in device for c in ",:"):
        raise ValueError(f"a serial device is an absolute path, e.g. {SERIAL_EXAMPLE}; "
                         f"got {url!r}")
    baud = int(baud_s) if baud_s else DEFAULT_BAUD
    if baud not in SERIAL_BAUDS:
        raise ValueError(f"baud rate {baud} is not one of "
                         f"{', '.join(map(str, SERIAL_BAUDS))} in {url!r}")
    return MavlinkUrl("serial", device=device, baud=baud)


# ---------------------------------------------------------------------------- transports


class Transport:
    """What the endpoint needs of a transport (datagrams or a framed stream)."""

    url: MavlinkUrl
    counters: LinkCounters
    peer: Any = None            # where a send goes by default (None: nowhere yet)

    def receive(self, timeout_s: float) -> list[tuple[bytes, Any]]:
        """Wait up to ``timeout_s`` for traffic, then everything queued: datagrams or
        whole packets, each with its source."""
        raise NotImplementedError

    def send(self, data: bytes, to: Any = None) -> bool:
        raise NotImplementedError

    def destination(self, to: Any = None) -> Any:
        """Where ``send(data, to)`` would go; None if nowhere (yet)."""
        return self.peer if to is None else to

    def accepted(self, source: Any) -> None:
        """A chunk from ``source`` held a packet the endpoint accepted."""

    def reply_address(self, source: Any) -> Any:
        return self.peer

    @property
    def local_address(self) -> tuple[str, int]:
        raise NotImplementedError

    def fileno(self) -> int:
        raise NotImplementedError

    def describe(self) -> str:
        return str(self.url)

    def close(self) -> None:
        raise NotImplementedError


class UdpTransport(Transport):
    """``udpin`` (bound; the peer is whoever last sent a good packet) or ``udpout``."""

    def __init__(self, url: MavlinkUrl, counters: LinkCounters) -> None:
        self.url, self.counters = url, counters
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peer = None
        try:
            if url.mode == "udpin":
                self.sock.bind((url.host, url.port))
            else:
                self.peer = socket.getaddrinfo(url.host, url.port, socket.AF_INET,
                                               socket.SOCK_DGRAM)[0][4]
                # Bind now so that replies to our ephemeral port are accepted.
                self.sock.bind(("0.0.0.0", 0))
        except OSError:
            self.sock.close()
            raise

    def receive(self, timeout_s: float) -> list[tuple[bytes, Any]]:
        if timeout_s > 0.0:
            ready, _, _ = select.select([self.sock], [], [], timeout_s)
            if not ready:
                return []
        out: list[tuple[bytes, Any]] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                # e.g. ICMP port unreachable reported on a later recv: not our input.
                return out
            self.counters.bytes_received += len(data)
            out.append((data, addr))

    def accepted(self, source: Any) -> None:
        if self.url.mode == "udpin" and source is not None:
            self.peer = source

    def reply_address(self, source: Any) -> Any:
        if self.url.mode == "udpin":
            return source or self.peer
        return self.peer

    def send(self, data: bytes, to: Any = None) -> bool:
        dest = self.destination(to)
        if dest is None:
            return False
        try:
            self.sock.sendto(data, dest)
            return True
        except OSError:
            self.counters.send_errors += 1
            return False

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()[:2]

    def fileno(self) -> int:
        return self.sock.fileno()

    def describe(self) -> str:
        host, port = self.local_address
        if self.url.mode == "udpin":
            return f"udpin:{host}:{port}"
        return f"udpout:{self.url.host}:{self.url.port} (from port {port})"

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


