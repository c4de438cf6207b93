"""The pymavlink adapter: the ONLY module in the project that imports pymavlink.

pymavlink's ``mavutil`` keeps import-time global state (the dialect and MAVLink version
chosen from environment variables, a global signing link id). This adapter avoids it: it
imports the generated MAVLink 2 ``ardupilotmega`` dialect (a superset of ``common``)
directly and runs its own sockets and serial ports (:mod:`rdv.mavlink.transports`), so
what it does never depends on what else was imported first.

* :func:`parse_url` (from :mod:`rdv.mavlink.transports`) reads the connection strings
  pymavlink and MAVProxy users type: ``udpin:``, ``udpout:``, ``udp:``, ``tcp:``,
  ``tcpin:`` ``HOST:PORT``, and a serial device (``/dev/ttyAMA0``, ``/dev/ttyAMA0,921600``,
  ``serial:/dev/ttyAMA0:921600``).
* :class:`MavEndpoint` is one MAVLink 2 endpoint on any of them: it decodes each datagram
  on its own (a malformed datagram cannot swallow the next one) and each packet cut from a
  byte stream (:mod:`rdv.mavlink.framing`: split packets carry over, garbage
  resynchronises), never raises on bad input, counts what it drops
  (:class:`LinkCounters`), and optionally signs outgoing packets and rejects unsigned or
  wrongly signed ones (MAVLink 2 signing, 32-byte key).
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
first and verifies the signature after, which is the lock-out.) On a byte stream the
framer only cuts packets out; the signature is checked on each whole packet, as on UDP.

The peer of a ``udpin`` endpoint is learned only from packets that decode *and* pass the
signature check, so garbage or an unsigned sender cannot redirect the telemetry (and on
``tcpin`` only such packets keep a client's claim on the one slot). Each accepted message
remembers the address it came from (:meth:`MavEndpoint.reply_address`), so that a reply
(COMMAND_ACK, a requested message) goes to whoever asked, even when several senders'
datagrams were read in one batch.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rdv.comms.config import ConfigError
from rdv.mavlink.framing import StreamFramer
from rdv.mavlink.streams import SerialPort, TcpClient, TcpServer
from rdv.mavlink.transports import LinkCounters, MavlinkUrl, Transport, UdpTransport, parse_url

__all__ = [
    "LinkCounters",
    "MavEndpoint",
    "MavlinkUrl",
    "check_signature",
    "mavlink",
    "message_info",
    "open_transport",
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


class _NullFile:
    def write(self, data: bytes) -> None:  # pymavlink wants a file; we send ourselves
        pass


def message_info(msgid: int) -> tuple[int, int] | None:
    """What the stream framer checks a packet against: the message's CRC extra and full
    payload length, or None for an id the dialect lacks."""
    cls = mavlink.mavlink_map.get(msgid)
    if cls is None:
        return None
    return cls.crc_extra, cls.unpacker.size


def open_transport(url: MavlinkUrl, counters: LinkCounters) -> Transport:
    """The transport of ``url``; OSError if it cannot be opened (a port taken, a host that
    does not resolve, a serial device missing, busy or not permitted)."""
    if url.mode in ("udpin", "udpout"):
        return UdpTransport(url, counters)
    framer = StreamFramer(message_info, counters)
    if url.mode == "tcp":
        return TcpClient(url, counters, framer)
    if url.mode == "tcpin":
        return TcpServer(url, counters, framer)
    return SerialPort(url, counters, framer)


class MavEndpoint:
    """One MAVLink 2 endpoint on a UDP socket, a TCP connection or a serial port.

    ``recv(timeout_s)`` waits up to ``timeout_s`` for traffic, then drains everything
    queued, and returns the accepted messages (pymavlink message objects). ``send(msg)``
    packs (and signs) a message and sends it to the peer; with ``udpin`` there is no peer
    until someone has spoken, with ``tcp``, ``tcpin`` or a serial port none while the
    connection is down, and ``send`` then returns False. Opening it raises OSError if the
    transport cannot be opened (see :func:`open_transport`).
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
        self.transport = open_transport(self.url, self.counters)

    @property
    def peer(self) -> Any:
        """Where a send goes by default: the udpout or udpin peer, the TCP peer, the serial
        device; None while there is none."""
        return self.transport.peer

    @property
    def local_address(self) -> tuple[str, int]:
        return self.transport.local_address

    def describe(self) -> str:
        """The transport as it is: ``tcpin:127.0.0.1:5760`` with the port it bound."""
        return self.transport.describe()

    def fileno(self) -> int:
        return self.transport.fileno()

    # ------------------------------------------------------------------ receive

    def recv(self, timeout_s: float = 0.0) -> list[Any]:
        """Accepted messages from everything queued (waiting up to ``timeout_s`` first)."""
        out: list[Any] = []
        for data, source in self.transport.receive(timeout_s):
            if not self.url.stream:
                self.counters.datagrams += 1
            if self._decode_datagram(data, out, source):
                self.transport.accepted(source)
        return out

    def reply_address(self, msg: Any) -> Any:
        """Where a reply to ``msg`` goes: its sender (udpin), the fixed peer (udpout), the
        live connection (streams: None)."""
        return self.transport.reply_address(getattr(msg, "_rdv_source", None))

    def _decode_datagram(self, data: bytes, out: list[Any], addr: Any = None) -> bool:
        """Decode one datagram (or one packet cut from a stream) into ``out``; True if it
        held at least one good message."""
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
        """Pack, sign (if enabled) and send ``msg`` to ``to`` (default: the peer; a stream
        has one peer, the live connection).

        Returns False if there is nowhere to send yet, or the send failed. Never raises: a
        message with a value its field cannot hold (an int16 speed in cm/s past 327 m/s, a
        NaN into an integer field) is counted in ``unencodable`` and dropped."""
        if self.transport.destination(to) is None:
            return False
        try:
            buf = msg.pack(self.mav)
        except (struct.error, ValueError, OverflowError, TypeError):
            self.counters.unencodable += 1
            return False
        self.mav.seq = (self.mav.seq + 1) % 256
        return self.transport.send(buf, to)

    def send_raw(self, data: bytes) -> bool:
        """Send raw bytes to the peer (for tests that need malformed input)."""
        return self.transport.send(data)

    def close(self) -> None:
        self.transport.close()
