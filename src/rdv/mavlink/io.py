"""The pymavlink adapter: the ONLY module in the project that imports pymavlink.

pymavlink's ``mavutil`` keeps import-time global state (the dialect and MAVLink version
chosen from environment variables, a global signing link id). This adapter avoids it: it
imports the generated MAVLink 2 ``ardupilotmega`` dialect (a superset of ``common``)
directly and runs its own UDP socket, so what it does never depends on what else was
imported first.

* :func:`parse_url` reads pymavlink's URL forms: ``udpout:HOST:PORT`` (send to a peer
  listening there, as SITL does), ``udpin:HOST:PORT`` (listen there and answer whoever
  spoke last) and ``udp:HOST:PORT`` (pymavlink's alias of ``udpin``).
* :class:`MavEndpoint` is one MAVLink 2 UDP endpoint: it decodes each datagram on its own
  (a malformed datagram cannot swallow the next one), never raises on bad input, counts
  what it drops (:class:`LinkCounters`), and optionally signs outgoing packets and rejects
  unsigned or wrongly signed ones (MAVLink 2 signing, 32-byte key).
* ``mavlink`` (re-exported) is the dialect module, for constants and message classes.

Signed input is checked as ArduPilot checks it (``mavlink_helpers.h:
mavlink_signature_check`` of the MAVLink C library ArduPilot builds, pymavlink 03f7c299;
``GCS_Signing.cpp``), by :func:`check_signature`, which replaces pymavlink's own: the
signature is verified **before** any stream state changes, so a packet with a bad
signature (whatever its link id, ids and time stamp, e.g. 2^48 − 1 copied onto the
genuine stream's ids) changes nothing and cannot lock the genuine sender out. Then, per
(link id, system id, component id) stream: a known stream's time stamp must be strictly
greater than its last one (no replay); a new stream's must not be more than 60 s behind
the endpoint's own time stamp; at most 16 streams are kept; an accepted time stamp ahead
of the endpoint's own moves its own forward. (pymavlink's check stores the time stamp
first and verifies the signature after, which is the lock-out.)

The peer of a ``udpin`` endpoint is learned only from packets that decode *and* pass the
signature check, so garbage or an unsigned sender cannot redirect the telemetry. Each
accepted message remembers the address it came from (:meth:`MavEndpoint.reply_address`),
so that a reply (COMMAND_ACK, a requested message) goes to whoever asked, even when
several senders' datagrams were read in one batch.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import os
import select
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rdv.comms.config import ConfigError

__all__ = [
    "LinkCounters",
    "MavEndpoint",
    "MavlinkUrl",
    "check_signature",
    "mavlink",
    "parse_signing_key",
    "parse_url",
    "signing_key_option",
    "write_signing_key_file",
]

MAVLINK_EPOCH_UNIX_S = 1420070400      # signing timestamps count 10 µs units from 2015-01-01
_HEADER_LEN_V1 = 6
NEW_STREAM_WINDOW = 6_000_000          # 60 s in 10 µs units (mavlink_signature_check)
MAX_SIGNING_STREAMS = 16               # MAVLINK_MAX_SIGNING_STREAMS


def check_signature(signing: Any, msgbuf: bytes, src_system: int, src_component: int) -> bool:
    """Accept a signed MAVLink 2 frame (``msgbuf``: header … CRC, link id, 48-bit time
    stamp, 48-bit signature) as ArduPilot does (see the module docstring). ``signing`` is
    pymavlink's ``MAVLinkSigning`` state: ``secret_key``, ``timestamp`` (the endpoint's
    own) and ``stream_timestamps``."""
    if len(msgbuf) < 13 or signing.secret_key is None:
        return False
    digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        return False                    # nothing has changed
    link_id = msgbuf[-13]
    timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
    key = (link_id, src_system, src_component)
    streams = signing.stream_timestamps
    last = streams.get(key)
    if last is None:
        if len(streams) >= MAX_SIGNING_STREAMS:
            return False
        if timestamp + NEW_STREAM_WINDOW < signing.timestamp:
            return False
    elif timestamp <= last:
        return False                    # a replay, or out of order
    streams[key] = timestamp
    if timestamp > signing.timestamp:
        signing.timestamp = timestamp
    return True


class _MAVLink(mavlink.MAVLink):
    """The dialect's MAVLink with :func:`check_signature` in place of pymavlink's."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        return check_signature(self.signing, msgbuf, srcSystem, srcComponent)


@dataclass(frozen=True, slots=True)
class MavlinkUrl:
    mode: str          # "udpin" or "udpout"
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


def parse_url(url: str) -> MavlinkUrl:
    """``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` / ``udp:HOST:PORT`` → MavlinkUrl.

    Raises ValueError with a one-line message for anything else (serial, TCP, ...).
    """
    parts = url.split(":")
    if len(parts) != 3:
        raise ValueError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {url!r}")
    mode, host, port_s = parts
    mode = {"udp": "udpin"}.get(mode, mode)
    if mode not in ("udpin", "udpout"):
        raise ValueError(f"only UDP is supported (udpin:, udpout:, udp:), got {url!r}")
    if not host:
        raise ValueError(f"missing host in {url!r}")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"port must be an integer in {url!r}") from None
    if not 0 < port < 65536 and not (mode == "udpin" and port == 0):
        raise ValueError(f"port must be in 1..65535 in {url!r}")
    return MavlinkUrl(mode, host, port)


def parse_signing_key(text: str) -> bytes:
    """A MAVLink 2 signing key given as 64 hex digits → 32 bytes (ValueError otherwise)."""
    t = text.strip().lower()
    if t.startswith("0x"):
        t = t[2:]
    if len(t) != 64:
        raise ValueError(f"must be 64 hex digits (32 bytes), got {len(t)} characters")
    try:
        return bytes.fromhex(t)
    except ValueError:
        raise ValueError("must be hexadecimal") from None


def signing_key_option(text: str | None, flag: str = "--signing-key",
                       path: str | None = None) -> bytes | None:
    """The ``--signing-key HEX`` / ``--signing-key-file PATH`` flags: None when neither is
    given, else the key (ConfigError naming the flag). The file holds the 64 hex digits
    and must not be readable by others (``rdv up`` writes one 0600 in a private 0700
    directory, so the key is never in a command line)."""
    if text is not None and path is not None:
        raise ConfigError(flag, "give --signing-key or --signing-key-file, not both")
    if path is not None:
        flag = "--signing-key-file"
        try:
            if os.stat(path).st_mode & 0o077:
                raise ConfigError(flag, f"{path}: readable by others (chmod 600 it)")
            with open(path, encoding="ascii", errors="replace") as f:
                text = f.read()
        except OSError as err:
            raise ConfigError(flag, f"{path}: {err.strerror or err}") from None
    if text is None:
        return None
    try:
        return parse_signing_key(text)
    except ValueError as err:
        raise ConfigError(flag, str(err)) from None


def write_signing_key_file(path: str | os.PathLike[str], key: bytes) -> None:
    """Write ``key`` as 64 hex digits to a new file only its owner can read (0600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")


@dataclass(slots=True)
class LinkCounters:
    """What the endpoint received and dropped (never raised)."""

    datagrams: int = 0          # UDP datagrams received
    messages: int = 0           # MAVLink messages accepted
    bad_data: int = 0           # undecodable runs: bad prefix, bad CRC, bad length, ...
    truncated: int = 0          # bytes left over at the end of a datagram (partial packet)
    unsigned_rejected: int = 0  # unsigned packets refused because signing is on
    bad_signature: int = 0      # signed packets whose signature or timestamp failed
    unknown_messages: int = 0   # well-formed packets of a message id the dialect lacks
    send_errors: int = 0
    unencodable: int = 0        # outgoing messages with a field its wire type cannot hold

    @property
    def dropped(self) -> int:
        return (self.bad_data + self.truncated + self.unsigned_rejected + self.bad_signature
                + self.unknown_messages)


class _NullFile:
    def write(self, data: bytes) -> None:  # pymavlink wants a file; we send ourselves
        pass


class MavEndpoint:
    """One MAVLink 2 endpoint on a UDP socket.

    ``recv(timeout_s)`` waits up to ``timeout_s`` for traffic, then drains everything
    queued, and returns the accepted messages (pymavlink message objects). ``send(msg)``
    packs (and signs) a message and sends it to the peer; with ``udpin`` there is no peer
    until someone has spoken, and ``send`` returns False.
    """

    def __init__(self, url: MavlinkUrl | str, *, source_system: int, source_component: int,
                 signing_key: bytes | None = None) -> None:
        self.url = parse_url(url) if isinstance(url, str) else url
        self.counters = LinkCounters()
        self.mav = _MAVLink(_NullFile(), source_system, source_component)
        self.mav.robust_parsing = True
        self.signing = signing_key is not None
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("signing key must be 32 bytes")
            s = self.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.allow_unsigned_callback = None        # unsigned → rejected
            s.link_id = 0
            s.timestamp = int(max(time.time() - MAVLINK_EPOCH_UNIX_S, 0.0) * 100_000)
        family = socket.AF_INET6 if ":" in self.url.host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peer: Any = None
        if self.url.mode == "udpin":
            self.sock.bind((self.url.host, self.url.port))
        else:
            self.peer = socket.getaddrinfo(self.url.host, self.url.port, family,
                                           socket.SOCK_DGRAM)[0][4]
            # Bind now so that replies to our ephemeral port are accepted.
            self.sock.bind(("::" if family == socket.AF_INET6 else "0.0.0.0", 0))

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()[:2]

    def fileno(self) -> int:
        return self.sock.fileno()

    # ------------------------------------------------------------------ receive

    def recv(self, timeout_s: float = 0.0) -> list[Any]:
        """Accepted messages from everything queued (waiting up to ``timeout_s`` first)."""
        if timeout_s > 0.0:
            ready, _, _ = select.select([self.sock], [], [], timeout_s)
            if not ready:
                return []
        out: list[Any] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                # e.g. ICMP port unreachable reported on a later recv: not our input.
                return out
            self.counters.datagrams += 1
            if self._decode_datagram(data, out, addr):
                if self.url.mode == "udpin":
                    self.peer = addr

    def reply_address(self, msg: Any) -> Any:
        """Where a reply to ``msg`` goes: its sender (udpin), or the fixed peer (udpout)."""
        if self.url.mode == "udpin":
            return getattr(msg, "_rdv_source", None) or self.peer
        return self.peer

    def _decode_datagram(self, data: bytes, out: list[Any], addr: Any = None) -> bool:
        """Decode one datagram into ``out``; True if it held at least one good message."""
        good = False
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raising on hostile input
            msgs = []
            self.counters.bad_data += 1
        for m in msgs:
            kind = m.get_type()
            if kind == "BAD_DATA":
                reason = str(getattr(m, "reason", ""))
                if "signature" in reason.lower():
                    raw = bytes(m.data)
                    signed = len(raw) > 2 and raw[0] == 0xFD and (raw[2] & 0x01)
                    if signed:
                        self.counters.bad_signature += 1
                    else:
                        self.counters.unsigned_rejected += 1
                else:
                    self.counters.bad_data += 1
            elif kind.startswith("UNKNOWN_"):
                self.counters.unknown_messages += 1
            else:
                self.counters.messages += 1
                m._rdv_source = addr
                out.append(m)
                good = True
        # A datagram is a whole number of packets; anything left is a truncated packet.
        mav = self.mav
        if len(mav.buf) - mav.buf_index > 0:
            self.counters.truncated += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = _HEADER_LEN_V1 + 2
        return good

    # ------------------------------------------------------------------ send

    def send(self, msg: Any, to: Any = None) -> bool:
        """Pack, sign (if enabled) and send ``msg`` to ``to`` (default: the peer).

        Returns False if there is nowhere to send yet, or the send failed. Never raises: a
        message with a value its field cannot hold (an int16 speed in cm/s past 327 m/s, a
        NaN into an integer field) is counted in ``unencodable`` and dropped."""
        dest = self.peer if to is None else to
        if dest is None:
            return False
        try:
            buf = msg.pack(self.mav)
        except (struct.error, ValueError, OverflowError, TypeError):
            self.counters.unencodable += 1
            return False
        try:
            self.mav.seq = (self.mav.seq + 1) % 256
            self.sock.sendto(buf, dest)
            return True
        except OSError:
            self.counters.send_errors += 1
            return False

    def send_raw(self, data: bytes) -> bool:
        """Send raw bytes to the peer (for tests that need malformed input)."""
        if self.peer is None:
            return False
        try:
            self.sock.sendto(data, self.peer)
            return True
        except OSError:
            self.counters.send_errors += 1
            return False

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()
