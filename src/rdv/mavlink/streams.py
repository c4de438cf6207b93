"""MAVLink over byte streams: ``tcp:``, ``tcpin:`` and serial ports. No pymavlink.

Each is a :class:`rdv.mavlink.transports.Transport` whose bytes a
:class:`rdv.mavlink.framing.StreamFramer` cuts into whole packets (a packet split across
reads carries over, garbage resynchronises at the next valid start), with one live
connection (or open port) at a time. A companion must ride out its autopilot's reboot:

* ``tcp:`` (:class:`TcpClient`) connects without blocking; a refused, failed or dropped
  connection is retried with back-off (0.1 s, doubling to 2 s, wall time) for as long as
  the endpoint lives; the partial packet of a dropped connection is counted ``truncated``.
  The host is resolved once, at start (a name that does not resolve is an error then).
* ``tcpin:`` (:class:`TcpServer`) serves one client at a time, as ArduPilot's SITL does
  (``libraries/AP_HAL_SITL/UARTDriver.cpp: _check_connection``, "we only want 1
  connection at a time"; 4.6.2, 1ebd4d996e). A newcomer replaces the client when that one
  is gone (closed, reset, or dead by TCP keep-alive: 5 s idle, then 3 probes 1 s apart),
  or when it has sent no packet the endpoint accepted for :data:`STALE_CLIENT_S`: so a
  silent squatter, or one whose packets fail the signature check, cannot hold the one
  slot. Otherwise the newcomer is closed at once (``clients_refused``; SITL leaves it
  waiting in its listen backlog instead).
* A serial port (:class:`SerialPort`) is opened raw (8N1, no flow control, no echo, no
  line editing: what ``UARTDriver.cpp: _uart_start_connection`` clears, and more),
  non-blocking and exclusive: an flock (as pyserial's ``exclusive`` takes; root too
  respects it) and TIOCEXCL (for openers that take none), so a second opener gets EBUSY
  and two processes cannot split its bytes. If it fails (a USB adapter unplugged, a
  hang-up) it is reopened with back-off, as SITL's ``_check_reconnect`` does. Opening
  it at start must work: a wrong path or a port without permission is an error. termios
  directly, not pyserial: raw mode and a baud rate are a dozen lines, and the project
  then needs no serial package at run time (pyserial is here only as MAVProxy's).

Writes never block: what the kernel does not take at once waits in a buffer of
:data:`SEND_BUFFER_BYTES` and goes out as the link drains; a packet that does not fit is
dropped whole (``send_errors``), so a slow serial link sheds packets, never half of one.
Connections made, lost and refused are counted (``connections``, ``connection_losses``,
``clients_refused``) and logged once each (``rdv.mavlink``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import select
import socket
import termios
import time
from typing import Any

from rdv.mavlink.framing import StreamFramer
from rdv.mavlink.transports import LinkCounters, MavlinkUrl, Transport

__all__ = ["SEND_BUFFER_BYTES", "STALE_CLIENT_S", "SerialPort", "TcpClient", "TcpServer"]

log = logging.getLogger("rdv.mavlink")

RECONNECT_FIRST_S = 0.1
RECONNECT_MAX_S = 2.0
CONNECT_TIMEOUT_S = 5.0
STALE_CLIENT_S = 5.0
SEND_BUFFER_BYTES = 16384
_READ_BYTES = 16384
_MAX_READS = 4                  # per receive (64 KB, 0.7 s of 921600 baud): a flood of
                                # bytes cannot hold the caller's loop


class _Stream(Transport):
    """A byte stream: one live connection (or open port) at a time, framed, with a send
    buffer; subclasses say how to (re)connect and what to watch."""

    _AFTER_LOSS = "reconnecting"

    def __init__(self, url: MavlinkUrl, counters: LinkCounters, framer: StreamFramer) -> None:
        self.url, self.counters, self.framer = url, counters, framer
        self._out = bytearray()
        self._backoff_s = RECONNECT_FIRST_S
        self._next_attempt = 0.0            # monotonic time of the next (re)connect
        self._said_waiting = False          # this outage has been logged
        self._working = False               # accepted packets came on this connection

    # ------------------------------------------------------------ what subclasses give

    def _connected_fd(self) -> Any:
        """The live connection (a socket or an fd), or None."""
        raise NotImplementedError

    def _maintain(self, now: float) -> None:
        """(Re)connect if due."""

    def _watch(self) -> tuple[list[Any], list[Any]]:
        """What to wait on besides the live connection: (readable, writable)."""
        return [], []

    def _on_extra(self, readable: list[Any], writable: list[Any], now: float) -> None:
        """Handle readiness of what :meth:`_watch` gave."""

    def _read(self, conn: Any) -> bytes:
        raise NotImplementedError

    def _write(self, conn: Any, data: bytes | bytearray) -> int:
        raise NotImplementedError

    def _drop_connection(self) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------ the shared loop

    @property
    def connected(self) -> bool:
        return self._connected_fd() is not None

    def receive(self, timeout_s: float) -> list[tuple[bytes, Any]]:
        deadline = time.monotonic() + max(timeout_s, 0.0)
        out: list[tuple[bytes, Any]] = []
        while True:
            now = time.monotonic()
            self._maintain(now)
            rlist, wlist = self._watch()
            conn = self._connected_fd()
            if conn is not None:
                rlist = [*rlist, conn]
                if self._out:
                    wlist = [*wlist, conn]
            wait = max(0.0, deadline - now)
            if self._connected_fd() is None and self._next_attempt > now:
                wait = min(wait, self._next_attempt - now)
            readable: list[Any] = []
            writable: list[Any] = []
            if rlist or wlist:
                with contextlib.suppress(OSError, ValueError):
                    readable, writable, _ = select.select(rlist, wlist, [], wait)
            elif wait > 0.0:
                time.sleep(wait)                # nothing to watch until the next attempt
            self._on_extra(readable, writable, time.monotonic())
            if conn is not None and conn is self._connected_fd():
                if conn in writable:
                    self._flush()
                if conn in readable:
                    self._drain(conn, out)
            if out or time.monotonic() >= deadline:
                return out

    def _drain(self, conn: Any, out: list[tuple[bytes, Any]]) -> None:
        for _ in range(_MAX_READS):
            try:
                data = self._read(conn)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:
                self._lost(f"read failed: {err.strerror or err}")
                return
            if not data:
                self._lost("closed by the other end")
                return
            self.counters.bytes_received += len(data)
            for packet in self.framer.feed(data):
                self.counters.datagrams += 1
                out.append((packet, None))
            if len(data) < _READ_BYTES:
                return

    def send(self, data: bytes, to: Any = None) -> bool:
        """Queue ``data`` (one whole packet) on the live connection and write what the
        kernel takes now; False if there is none, or the buffer is full."""
        if self._connected_fd() is None:
            return False
        if len(self._out) + len(data) > SEND_BUFFER_BYTES:
            self.counters.send_errors += 1
            return False
        self._out += data
        return self._flush()

    def _flush(self) -> bool:
        conn = self._connected_fd()
        while self._out and conn is not None:
            try:
                n = self._write(conn, self._out)
            except (BlockingIOError, InterruptedError):
                return True
            except OSError as err:
                self.counters.send_errors += 1
                self._lost(f"write failed: {err.strerror or err}")
                return False
            del self._out[:n]
        return True

    def accepted(self, source: Any) -> None:
        """A packet the endpoint accepted: the link works (said once per connection)."""
        if not self._working:
            self._working = True
            self._backoff_s = RECONNECT_FIRST_S
            self._said_waiting = False
            peer = self.peer
            if isinstance(peer, tuple):
                peer = ":".join(map(str, peer[:2]))
            log.info("MAVLink %s: link up (%s)", self.describe(), peer)

    def _lost(self, why: str) -> None:
        """The connection is gone: forget its partial packet and unsent bytes, and try
        again after the back-off (the first one if it carried accepted packets). Said once
        per outage: a link that keeps failing is not logged at every attempt."""
        self.counters.connection_losses += 1
        self._drop_connection()
        self.framer.reset()
        self._out.clear()
        if self._working:
            self._working = False
            log.warning("MAVLink %s: %s; %s", self.describe(), why, self._AFTER_LOSS)
            self._said_waiting = True
        self._failed_attempt(why)

    def _failed_attempt(self, why: str) -> None:
        if not self._said_waiting:
            log.info("MAVLink %s: %s; %s, every %g s at most", self.describe(), why,
                     self._AFTER_LOSS, RECONNECT_MAX_S)
            self._said_waiting = True
        self._next_attempt = time.monotonic() + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, RECONNECT_MAX_S)

    def _made(self, what: str) -> None:
        log.debug("MAVLink %s: %s", self.describe(), what)
        self.counters.connections += 1

    def destination(self, to: Any = None) -> Any:
        return self.peer                 # one peer: the live connection, whichever it is

    def reply_address(self, source: Any) -> Any:
        return None

    def close(self) -> None:
        self._drop_connection()


def _tune(sock: socket.socket) -> None:
    """TCP_NODELAY (small packets go out at once, as SITL sets it) and keep-alive (a dead
    peer is noticed in about 8 s)."""
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
    for name, value in (("TCP_KEEPIDLE", 5), ("TCP_KEEPINTVL", 1), ("TCP_KEEPCNT", 3)):
        if hasattr(socket, name):
            sock.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)


class TcpClient(_Stream):
    """``tcp:HOST:PORT``: connects without blocking, and again whenever it is lost."""

    def __init__(self, url: MavlinkUrl, counters: LinkCounters, framer: StreamFramer) -> None:
        super().__init__(url, counters, framer)
        self._address = self._resolve()           # a name that does not resolve: OSError
        self.sock: socket.socket | None = None
        self._connecting_since: float | None = None
        self._maintain(time.monotonic())

    def _resolve(self) -> Any:
        return socket.getaddrinfo(self.url.host, self.url.port, socket.AF_INET,
                                  socket.SOCK_STREAM)[0][4]

    @property
    def peer(self) -> Any:                        # type: ignore[override]
        return (self._address if self.sock is not None and self._connecting_since is None
                else None)

    def _connected_fd(self) -> Any:
        return self.sock if self._connecting_since is None else None

    def _maintain(self, now: float) -> None:
        if self.sock is None and now >= self._next_attempt:
            self._start_connect(now)
        elif (self._connecting_since is not None
              and now - self._connecting_since > CONNECT_TIMEOUT_S):
            self._close_socket()
            self._failed_attempt(f"no answer in {CONNECT_TIMEOUT_S:g} s")

    def _start_connect(self, now: float) -> None:
        # The address resolved at start: a name looked up again here could block the
        # caller's loop for seconds on every attempt.
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        code = sock.connect_ex(self._address)
        if code not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EAGAIN):
            sock.close()
            self._failed_attempt(os.strerror(code))
            return
        self.sock = sock
        self._connecting_since = now
        if code == 0:
            self._connected()

    def _watch(self) -> tuple[list[Any], list[Any]]:
        if self.sock is not None and self._connecting_since is not None:
            return [], [self.sock]
        return [], []

    def _on_extra(self, readable: list[Any], writable: list[Any], now: float) -> None:
        if self._connecting_since is None or self.sock not in writable:
            return
        assert self.sock is not None
        code = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if code == 0:
            self._connected()
        else:
            self._close_socket()
            self._failed_attempt(os.strerror(code))

    def _connected(self) -> None:
        assert self.sock is not None
        self._connecting_since = None
        _tune(self.sock)
        self._made("connected")

    def _read(self, conn: Any) -> bytes:
        return conn.recv(_READ_BYTES)

    def _write(self, conn: Any, data: bytes | bytearray) -> int:
        return conn.send(data)

    def _close_socket(self) -> None:
        if self.sock is not None:
            with contextlib.suppress(OSError):
                self.sock.close()
        self.sock = None
        self._connecting_since = None

    def _drop_connection(self) -> None:
        self._close_socket()

    @property
    def local_address(self) -> tuple[str, int]:
        if self.sock is None:
            return ("", 0)
        with contextlib.suppress(OSError):
            return self.sock.getsockname()[:2]
        return ("", 0)

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else -1


class TcpServer(_Stream):
    """``tcpin:HOST:PORT``: listens; one client at a time (see the module docstring)."""

    _AFTER_LOSS = "waiting for a client"

    def __init__(self, url: MavlinkUrl, counters: LinkCounters, framer: StreamFramer) -> None:
        super().__init__(url, counters, framer)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.listener.bind((url.host, url.port))
            self.listener.listen(4)
            self.listener.setblocking(False)
        except OSError:
            self.listener.close()
            raise
        self.client: socket.socket | None = None
        self.peer = None
        self._last_good = 0.0

    def _connected_fd(self) -> Any:
        return self.client

    def _watch(self) -> tuple[list[Any], list[Any]]:
        return [self.listener], []

    def _on_extra(self, readable: list[Any], writable: list[Any], now: float) -> None:
        if self.listener not in readable:
            return
        for _ in range(8):
            try:
                sock, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:                     # e.g. ECONNABORTED: that one is gone
                continue
            if self.client is not None and now - self._last_good < STALE_CLIENT_S:
                self.counters.clients_refused += 1
                n = self.counters.clients_refused
                if n & (n - 1) == 0:                # 1, 2, 4, 8, ...: a flood is not logged
                    log.info("MAVLink %s: refused %s while %s holds the link (%d so far)",
                             self.describe(), addr, self.peer, n)
                with contextlib.suppress(OSError):
                    sock.close()
                continue
            if self.client is not None:
                log.info("MAVLink %s: %s sent nothing accepted for %g s; %s replaces it",
                         self.describe(), self.peer, STALE_CLIENT_S, addr)
                self._lost("replaced")
            sock.setblocking(False)
            _tune(sock)
            self.client, self.peer, self._last_good = sock, addr, now
            self._made(f"client {addr}")

    def accepted(self, source: Any) -> None:
        self._last_good = time.monotonic()
        super().accepted(source)

    def _failed_attempt(self, why: str) -> None:
        """A listener retries nothing: it waits for the next client."""

    def _read(self, conn: Any) -> bytes:
        return conn.recv(_READ_BYTES)

    def _write(self, conn: Any, data: bytes | bytearray) -> int:
        return conn.send(data)

    def _drop_connection(self) -> None:
        if self.client is not None:
            with contextlib.suppress(OSError):
                self.client.close()
        self.client = self.peer = None

    @property
    def local_address(self) -> tuple[str, int]:
        return self.listener.getsockname()[:2]

    def fileno(self) -> int:
        return self.listener.fileno()

    def describe(self) -> str:
        host, port = self.local_address
        return f"tcpin:{host}:{port}"

    def close(self) -> None:
        self._drop_connection()
        with contextlib.suppress(OSError):
            self.listener.close()


class SerialPort(_Stream):
    """A serial device, raw, at its baud rate; reopened with back-off if it fails."""

    _AFTER_LOSS = "reopening it"

    def __init__(self, url: MavlinkUrl, counters: LinkCounters, framer: StreamFramer) -> None:
        super().__init__(url, counters, framer)
        self.fd: int | None = None
        self._open()                            # at start, failing is an error (OSError)
        self._made("open")

    @property
    def peer(self) -> Any:                       # type: ignore[override]
        return self.url.device if self.fd is not None else None

    def _open(self) -> None:
        fd = os.open(self.url.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OSError(errno.EBUSY, "in use by another process") from None
        try:
            _make_raw(fd, self.url.baud)
            fcntl.ioctl(fd, termios.TIOCEXCL)
        except termios.error as err:
            os.close(fd)
            code = err.args[0] if err.args else errno.ENOTTY
            raise OSError(code, f"not a serial port ({os.strerror(code)})") from None
        except OSError:
            os.close(fd)
            raise
        self.fd = fd

    def _connected_fd(self) -> Any:
        return self.fd

    def _maintain(self, now: float) -> None:
        if self.fd is None and now >= self._next_attempt:
            try:
                self._open()
            except OSError as err:
                self._failed_attempt(f"cannot reopen: {err.strerror or err}")
                return
            self._made("reopened")

    def _read(self, conn: Any) -> bytes:
        return os.read(conn, _READ_BYTES)

    def _write(self, conn: Any, data: bytes | bytearray) -> int:
        return os.write(conn, data)

    def _drop_connection(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                fcntl.ioctl(self.fd, termios.TIOCNXCL)
            with contextlib.suppress(OSError):
                os.close(self.fd)
        self.fd = None

    @property
    def local_address(self) -> tuple[str, int]:
        return (self.url.device, self.url.baud)

    def fileno(self) -> int:
        return self.fd if self.fd is not None else -1


def _make_raw(fd: int, baud: int) -> None:
    """8N1, raw, no flow control, reads return what is there (VMIN = VTIME = 0)."""
    iflag, oflag, cflag, lflag, _, _, cc = termios.tcgetattr(fd)
    iflag &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP
               | termios.INLCR | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF
               | termios.IXANY | termios.IMAXBEL | termios.INPCK)
    oflag &= ~(termios.OPOST | termios.ONLCR)
    lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN
               | termios.ECHOE | termios.ECHOK | termios.ECHOCTL | termios.ECHOKE)
    cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | termios.CRTSCTS)
    cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
    cc[termios.VMIN] = 0
    cc[termios.VTIME] = 0
    speed = getattr(termios, f"B{baud}")
    termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])
