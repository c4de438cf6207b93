"""Publishing that never raises: every message a process sends goes through an Outbox.

A message that cannot go on the wire (a value outside the codec's limits: a body far out,
a guidance of 1e9 m/s from a hostile neighbour's beacon) raises
:class:`rdv.comms.codec.EncodeError`, and a put on a session that is closing can raise
from Zenoh. Either would end the process, and with it the swarm's world or an agent.
:meth:`Outbox.send` instead counts the message as *unsent*, by message type, describes
the first failure of each type and cause once (to ``on_fault``, which the process logs),
and returns None; the process goes on.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Protocol

from rdv.comms import codec
from rdv.comms.messages import Message

__all__ = ["Outbox", "Sink"]


class Sink(Protocol):
    """What a message is put on: a declared publisher (:class:`rdv.comms.session.Publisher`)."""

    def put(self, payload: bytes) -> None: ...


class Outbox:
    """Encodes and puts a process's messages; what cannot be sent is counted and dropped.

    ``on_fault(text)`` is called once per message type and cause (``encode``: the codec
    refused a value, ``put``: the session refused the payload), with one line that says
    what and why. ``unsent`` counts every message dropped, by type.
    """

    def __init__(self, on_fault: Callable[[str], None]) -> None:
        self.on_fault = on_fault
        self.unsent: Counter[str] = Counter()
        self._said: set[tuple[str, str]] = set()

    @property
    def total_unsent(self) -> int:
        return sum(self.unsent.values())

    def send(self, sink: Sink, msg: Message) -> bytes | None:
        """Encode ``msg`` and put it on ``sink``; its payload, or None if it was dropped."""
        what = type(msg).TYPE  # type: ignore[attr-defined]
        try:
            payload = codec.encode(msg)
        except codec.EncodeError as err:
            self._drop(what, "encode", f"a {what} message cannot be encoded ({err})")
            return None
        return payload if self.put(sink, payload, what) else None

    def put(self, sink: Sink, payload: bytes, what: str) -> bool:
        """Put an encoded ``what`` message (a re-send); False if the session refused it."""
        try:
            sink.put(payload)
            return True
        except Exception as err:  # zenoh's ZError, a session closing under us, ...
            self._drop(what, "put", f"a {what} message could not be put "
                                    f"({type(err).__name__}: {str(err)[:160]})")
            return False

    def _drop(self, what: str, cause: str, text: str) -> None:
        self.unsent[what] += 1
        if (what, cause) not in self._said:
            self._said.add((what, cause))
            self.on_fault(f"{text}: dropped, and every further one counted (not logged)")
