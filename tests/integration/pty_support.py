"""A serial cable for the integration tests (not a test module): two pseudo-terminals
joined back to back.

A pseudo-terminal pair (``os.openpty()``) has one end with a path (the slave,
``/dev/pts/N``) and one without (the master, an fd of this process). A flight controller
and a companion computer each open a *device*, so :class:`NullModem` makes two pairs and
relays between their masters in a thread of the test process: what is written to one
slave is read from the other, as over a cable between two UARTs. It relays in pieces of
at most ``chunk`` bytes (so packets cross it cut at arbitrary places), counts the bytes
each way, and holds a raw slave fd of each pair open, so that an end may close and reopen
its device while the cable lives (as a real port survives its user). Stopped by
:meth:`NullModem.close` (the thread is joined, every fd closed).
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import tty

__all__ = ["NullModem"]


class NullModem:
    def __init__(self, chunk: int = 23) -> None:
        self.chunk = chunk
        self._masters: list[int] = []
        self._slaves: list[int] = []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)                   # raw before anyone opens the device
            os.set_blocking(master, False)
            self._masters.append(master)
            self._slaves.append(slave)
        self.paths = (os.ttyname(self._slaves[0]), os.ttyname(self._slaves[1]))
        self.bytes_relayed = [0, 0]             # a → b, b → a
        self._pending = [bytearray(), bytearray()]
        self._wake_r, self._wake_w = os.pipe()
        self._stop = False
        self._thread = threading.Thread(target=self._relay, name="null-modem", daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        a, b = self._masters
        while not self._stop:
            want_write = [m for m, p in zip((b, a), self._pending, strict=True) if p]
            readable, writable, _ = select.select([a, b, self._wake_r], want_write, [], 1.0)
            for i, (src, dst) in enumerate(((a, b), (b, a))):
                if src in readable:
                    with contextlib.suppress(BlockingIOError, OSError):
                        data = os.read(src, 4096)   # EIO: no one has the device open
                        if len(self._pending[i]) < 1 << 20:
                            self._pending[i] += data
                if dst in writable or self._pending[i]:
                    self._write(i, dst)

    def _write(self, i: int, dst: int) -> None:
        pending = self._pending[i]
        while pending:
            try:
                n = os.write(dst, pending[:self.chunk])
            except (BlockingIOError, OSError):
                return
            del pending[:n]
            self.bytes_relayed[i] += n

    def close(self) -> None:
        self._stop = True
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=5)
        for fd in (*self._masters, *self._slaves, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> NullModem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
