"""The receive side's rules, shared by every process (pure: no I/O, no threads).

* :func:`receive` decodes a payload (:mod:`rdv.comms.codec`) and checks its sender: a
  message must carry the ``src`` of its key's owner (:func:`rdv.comms.keys.sender_of`).
  Anything else is refused, counted and never raised.
* :class:`Rejections` counts what a process refused, by reason and by source key (a
  bounded number of keys), and logs the first refusal from each key once.
* :class:`ClockFollower` follows a sender's sim clock through the stamps of its
  messages, so that no single stamp can pin it or move it far ahead.
* :func:`future_bound_s` is the bound past which a time stamp is "in the future".

**No time stamp can pin state.** Receivers keep the newest message per key by its time
stamp, so one message stamped far ahead (t = 1e9) would make every later genuine one
look old. Each receiver therefore refuses (reason ``future``) a message stamped more
than ``ahead_s`` after the clock it follows: an agent, its world clock (the world's
``Clock`` messages) and its own odometry; the world, its own tick time (one step);
``rdv up`` and the monitor, the world clock. ``ahead_s`` comes from the scenario
(:func:`future_bound_s`): 1 s, or five control periods plus two clock periods if that is
longer; in a paced run it grows by the clock's speed times WALL_LAG_S (half a wall
second of delivery and scheduling lag on a loaded machine is that much sim time at K×).
Messages from a sender that acts at another phase, or travels a little faster than the
clock, are well within it; a forged stamp can hold a neighbour's entry, or an agent's
control, for at most that long.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, TypeVar

from rdv.comms import codec, keys
from rdv.comms.messages import MAX_REJECTION_SOURCES
from rdv.comms.messages import Rejections as RejectionCounts

__all__ = ["OTHER_SOURCES", "WALL_LAG_S", "ClockFollower", "Rejections", "future_bound_s",
           "receive"]

T = TypeVar("T")
OTHER_SOURCES = "other"         # the source key of rejections past MAX_REJECTION_SOURCES
_MAX_KEY = 256
WALL_LAG_S = 0.5                # wall s of lag a stamp may carry, times the run's speed


def future_bound_s(control_period_s: float, clock_period_s: float = 0.1) -> float:
    """How far ahead of a receiver's clock a time stamp may be (sim s): 1 s, or five
    control periods and two periods of the world clock if that is longer."""
    return max(1.0, 5.0 * control_period_s + 2.0 * clock_period_s)


class Rejections:
    """What one process (or one agent) refused: counts by reason and by source key.

    At most MAX_REJECTION_SOURCES keys are named (then ``"other"``), and a key longer than
    256 characters is cut, so that a stream of junk on ever new keys cannot grow it. With
    a ``logger``, the first refusal from each key is logged (once; the rest are counted).
    """

    def __init__(self, logger: logging.Logger | None = None, what: str = "bad message") -> None:
        self.logger = logger
        self.what = what
        self.by_reason: dict[str, int] = {}
        self.by_source: dict[str, int] = {}
        self.total = 0

    def __call__(self, key: str, reason: str, detail: str = "") -> None:
        self.total += 1
        self.by_reason[reason] = self.by_reason.get(reason, 0) + 1
        source = key if len(key) <= _MAX_KEY else key[:_MAX_KEY - 1] + "…"
        n = self.by_source.get(source)
        if n is None and len(self.by_source) >= MAX_REJECTION_SOURCES:
            source = OTHER_SOURCES
            n = self.by_source.get(source)
        self.by_source[source] = (n or 0) + 1
        if n is None and self.logger is not None:
            self.logger.warning("%s from %s: %s%s (logged once per source; further ones are "
                                "only counted)", self.what, source, reason,
                                f" ({detail})" if detail else "")

    def counts(self) -> RejectionCounts:
        """The counts as they travel in a status (:class:`rdv.comms.messages.Rejections`)."""
        return RejectionCounts(by_reason=tuple(sorted(self.by_reason.items())),
                               by_source=tuple(sorted(self.by_source.items())))


def receive(key: str, payload: Any, expected: type[T], reject: Any) -> T | None:
    """The message of type ``expected`` in ``payload`` received on ``key``, or None after
    ``reject(key, reason, detail)`` when it does not decode (the codec's reasons) or does
    not carry the src of the key's owner (reason ``src``)."""
    try:
        msg = codec.decode(payload, expected)
    except codec.DecodeError as err:
        reject(key, err.reason, str(err))
        return None
    owner = keys.sender_of(key)
    if msg.src != owner:  # type: ignore[attr-defined]
        reject(key, "src", f"sender {msg.src} is not the owner of the key ({owner})")  # type: ignore[attr-defined]
        return None
    return msg


class ClockFollower:
    """A sender's sim clock, followed through the stamps of its messages.

    ``t`` is the newest stamp accepted (``start_s`` before the first one; None: the first
    stamp is taken as it is). :meth:`offer` accepts a stamp at most ``ahead_s`` after
    ``t`` (an older one is accepted too, and leaves ``t`` where it is) and refuses one
    further ahead, which is remembered: if the next refused stamp lies within ``ahead_s``
    after it, the clock really jumped (messages lost on the way) and is followed there.
    So a single forged stamp can neither pin the clock nor move it more than ``ahead_s``.
    The clock never goes back. The bound is :attr:`bound_s`: ``ahead_s``, plus the speed
    the sender's clock last said it runs at (sim s per wall s; 0 in lockstep) times
    WALL_LAG_S.
    """

    def __init__(self, ahead_s: float, start_s: float | None = None) -> None:
        if not ahead_s > 0.0:
            raise ValueError(f"ahead_s must be > 0, got {ahead_s!r}")
        self.ahead_s = ahead_s
        self.t = start_s
        self.speed = 0.0
        self._candidate: float | None = None

    @property
    def bound_s(self) -> float:
        return self.ahead_s + self.speed * WALL_LAG_S

    def offer(self, t: float, speed: float | None = None) -> bool:
        """Take one stamp (sim s; with the speed its clock runs at, when it says so);
        False if it is refused as too far ahead."""
        held = self.t
        bound = self.bound_s
        if held is None or t <= held + bound:
            self.t = t if held is None else max(held, t)
        else:
            c = self._candidate
            if c is None or not c < t <= c + bound:
                self._candidate = t
                return False
            self.t, self._candidate = t, None
        if speed is not None:
            self.speed = speed
        return True

    def ahead(self, t: float) -> bool:
        """Whether stamp ``t`` (of another stream) is too far ahead of this clock; never,
        before the clock has a time."""
        return self.t is not None and t > self.t + self.bound_s

    def refuse_ahead(self, key: str, what: str, t: float,
                     reject: Callable[[str, str, str], None]) -> bool:
        """:meth:`ahead`, and if so ``reject(key, "future", why)`` naming ``what`` and both
        times; True when refused."""
        if not self.ahead(t):
            return False
        reject(key, "future", f"{what} stamped t = {t:g} s, the world clock is at "
                              f"{self.t:g} s")
        return True
