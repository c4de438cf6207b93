"""One typed inbox per process: what its subscriptions deliver, handled on its main thread.

Subscription callbacks run on Zenoh's threads holding the GIL, so they only enqueue.
A process registers one handler per subscription and drains the inbox from its main
loop::

    inbox = Inbox(parent_pid=config.parent_pid, logger=log)
    bus.subscribe(keys.cmds_all(swarm), inbox.messages(Command, on_command))
    bus.subscribe_liveliness(keys.alive_all(swarm), inbox.raw(on_alive))
    while not inbox.stopped:
        inbox.drain(timeout_s=0.1)

* :meth:`Inbox.raw` handlers take ``(key, payload)`` as Zenoh delivered it (liveliness:
  ``(key, alive)``); :meth:`Inbox.messages` handlers take ``(key, message)`` and see only
  valid messages from the key's owner (:func:`rdv.comms.receive.receive`): the rest are
  counted in ``inbox.rejections`` (by reason and source key, the first from each key
  logged) and never raised. Decoding happens on the main thread, when drained.
* Stop signals (SIGINT/SIGTERM, with ``stop_signals``) and the parent check (children of
  ``rdv up`` exit when their launcher is gone, ``parent_pid``) are handled here, once:
  :attr:`Inbox.stop_reason` says why the process should stop.
"""

from __future__ import annotations

import logging
import queue
import signal
import time
from collections.abc import Callable
from typing import Any

from rdv.comms.proc import parent_alive
from rdv.comms.receive import Rejections, receive

__all__ = ["Inbox"]

_STOP = object()
PARENT_CHECK_WALL_S = 1.0


class Inbox:
    """The queue between a process's subscriptions and its main loop (see the module)."""

    def __init__(self, parent_pid: int | None = None, *, stop_signals: bool = True,
                 logger: logging.Logger | None = None, what: str = "bad message") -> None:
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.parent_pid = parent_pid
        self.rejections = Rejections(logger, what)
        self.stop_reason: str | None = None
        self.stop_requests = 0          # how many (a monitor lingers after the first)
        self._next_parent_check = time.monotonic() + PARENT_CHECK_WALL_S
        if stop_signals:
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._on_signal)

    # ------------------------------------------------------------------ registering
    def raw(self, handler: Callable[[str, Any], None]) -> Callable[[str, Any], None]:
        """A subscription callback that queues ``handler(key, payload)``."""
        put = self._q.put
        return lambda key, payload: put((handler, key, payload))

    def messages(self, cls: type, handler: Callable[[str, Any], None],
                 reject: Callable[[str, str, str], None] | None = None
                 ) -> Callable[[str, bytes], None]:
        """A subscription callback that queues the payload; when drained, ``handler(key,
        message)`` gets it if it is a valid ``cls`` from the key's owner, and ``reject``
        (default: :attr:`rejections`) counts it otherwise."""
        count = self.rejections if reject is None else reject

        def decode(key: str, payload: bytes) -> None:
            msg = receive(key, payload, cls, count)
            if msg is not None:
                handler(key, msg)
        return self.raw(decode)

    def put(self, handler: Callable[[str, Any], None], key: str, payload: Any) -> None:
        """Queue one item from anywhere (a thread, a signal handler)."""
        self._q.put((handler, key, payload))

    # ------------------------------------------------------------------ stopping
    def _on_signal(self, signum: int, frame: object) -> None:
        self._q.put((_STOP, signal.Signals(signum).name, None))   # SimpleQueue.put: reentrant

    def stop(self, reason: str) -> None:
        """Ask the main loop to stop (thread-safe: it is queued)."""
        self._q.put((_STOP, reason, None))

    @property
    def stopped(self) -> bool:
        return self.stop_reason is not None

    def check_parent(self, now: float | None = None) -> None:
        """Stop if the parent launcher is gone (checked at most once a wall second)."""
        now = time.monotonic() if now is None else now
        if now >= self._next_parent_check:
            self._next_parent_check = now + PARENT_CHECK_WALL_S
            if self.stop_reason is None and not parent_alive(self.parent_pid):
                self.stop_reason = "parent exited"

    # ------------------------------------------------------------------ draining
    def drain(self, timeout_s: float = 0.0, budget_s: float | None = None,
              max_items: int | None = None) -> int:
        """Handle what is queued: wait up to ``timeout_s`` wall seconds for the first item,
        then handle items until the queue is empty, ``max_items`` were handled or
        ``budget_s`` wall seconds have passed (a backlog is left for the next call).
        Returns how many were handled. A stop request sets :attr:`stop_reason` (the first
        one counts; :attr:`stop_requests` counts them all) and is handled like any other
        item."""
        q = self._q
        try:
            item = q.get(timeout=timeout_s) if timeout_s > 0.0 else q.get_nowait()
        except queue.Empty:
            self.check_parent()
            return 0
        stop_at = None if budget_s is None else time.monotonic() + budget_s
        n = 0
        while True:
            handler, key, payload = item
            n += 1
            if handler is _STOP:
                self.stop_requests += 1
                if self.stop_reason is None:
                    self.stop_reason = key
            else:
                handler(key, payload)
            if (max_items is not None and n >= max_items) or (
                    stop_at is not None and time.monotonic() >= stop_at):
                break
            try:
                item = q.get_nowait()
            except queue.Empty:
                break
        self.check_parent()
        return n
