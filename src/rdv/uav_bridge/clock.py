"""The vehicle's step clocks: who decides how far the bridge's flight model may run.

The bridge steps its flight model in fixed sim-time steps; a :class:`SimClock` says up to
which sim time it may step *now* (:meth:`SimClock.horizon_s`) and how long the loop may
block on its socket before asking again (:meth:`SimClock.wait_hint_s`). Every delay
and timeout in the bridge (telemetry intervals, the setpoint failsafe, link loss) is
measured in this sim time.

* :class:`PacedClock` is the bridge's own pacer: sim time runs at ``speed`` × wall time
  (1 = real time), or as fast as the CPU allows with ``speed = 0``.
* :class:`FollowedClock` follows an external sim clock given as any zero-argument callable
  returning the latest time (or None before the first tick): the bridge never steps past
  it. It has no transport dependency.
* :class:`WorldClockSubscriber` (``--clock world``) is the same idea for the world
  process's clock over Zenoh (``rdv/<swarm>/clock``, :class:`rdv.comms.messages.Clock`:
  t = tick · dt, the requested speed and the measured rate), so the aircraft's sim time
  is the swarm's. Between two clock messages (the world publishes them every few ticks)
  the horizon is extrapolated at the measured rate, by at most one clock period, when
  the world runs paced (speed > 0); in lockstep (speed 0) never: the bridge never steps
  past a time the world has published. The horizon never goes backwards. A clock
  message is taken as every receiver takes one (:mod:`rdv.comms.receive`): it must
  decode and come from the world's key, and one stamped more than ``ahead_s`` after the
  clock followed so far is refused (a :class:`~rdv.comms.receive.ClockFollower`), so a
  single forged stamp cannot set the bridge running free towards it; ``rejected``
  counts the refusals. Zenoh is reached only through :mod:`rdv.comms.session`, which
  imports it only when a session opens.

(The swarm's own sim-time conventions, the world's tick grid and its pacer, are
:mod:`rdv.comms.clock`.)
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Protocol

from rdv.comms import keys
from rdv.comms.messages import Clock
from rdv.comms.receive import ClockFollower, Rejections, future_bound_s, receive
from rdv.comms.session import Bus, SessionOptions

__all__ = ["FollowedClock", "PacedClock", "SimClock", "WorldClockSubscriber"]


class SimClock(Protocol):
    def start_s(self) -> float | None:
        """The sim time of the bridge's first step, or None while not yet known."""
        ...

    def horizon_s(self) -> float:
        """The sim time up to which the bridge may step now (inf: no limit)."""
        ...

    def wait_hint_s(self, next_step_s: float) -> float:
        """Wall seconds to block on I/O before the step at ``next_step_s`` may run;
        0 when it is due now. The bridge asks before every step."""
        ...


class PacedClock:
    """Sim time = start + speed × (wall − wall at start); ``speed = 0`` runs unpaced.

    If the bridge falls behind by more than ``max_lag_s`` of sim time (a stalled CPU, a
    debugger), the clock slips rather than letting the model sprint to catch up; slips are
    counted in :attr:`slips`.
    """

    def __init__(self, speed: float, *, start_s: float = 0.0, max_lag_s: float = 0.5,
                 wall: Callable[[], float] = time.monotonic) -> None:
        if not (speed >= 0.0 and math.isfinite(speed)):
            raise ValueError(f"speed must be a finite number ≥ 0, got {speed}")
        self.speed = speed
        self._wall = wall
        self._wall0 = wall()
        self._start = start_s
        self.max_lag_s = max_lag_s
        self.slips = 0

    def start_s(self) -> float | None:
        return self._start

    def horizon_s(self) -> float:
        if self.speed == 0.0:
            return math.inf
        return self._start + self.speed * (self._wall() - self._wall0)

    def wait_hint_s(self, next_step_s: float) -> float:
        if self.speed == 0.0:
            return 0.0
        h = self.horizon_s()
        lag = h - next_step_s
        if lag > self.max_lag_s:
            # Re-anchor so that next_step_s is due now.
            self._wall0 += lag / self.speed
            self.slips += 1
            return 0.0
        return max(0.0, (next_step_s - h) / self.speed)


class FollowedClock:
    """Follow an external sim clock: step no further than the latest time received.

    ``latest`` returns the most recent external sim time in seconds, or None before the
    first one arrives. The bridge's sim time then *is* the external time (its first step
    starts at the first time received).
    """

    def __init__(self, latest: Callable[[], float | None], *, poll_s: float = 0.002) -> None:
        self._latest = latest
        self.poll_s = poll_s

    def start_s(self) -> float | None:
        return self._latest()

    def horizon_s(self) -> float:
        t = self._latest()
        return -math.inf if t is None else t

    def wait_hint_s(self, next_step_s: float) -> float:
        return 0.0 if self.horizon_s() >= next_step_s else self.poll_s


class WorldClockSubscriber:
    """The latest world clock of one swarm, with a bounded extrapolation."""

    def __init__(self, swarm: str, options: SessionOptions, *, bus: Bus | None = None,
                 wall: Callable[[], float] = time.monotonic,
                 ahead_s: float = future_bound_s(0.1)) -> None:
        self._wall = wall
        self._lock = threading.Lock()
        self._t: float | None = None       # latest published sim time
        self._t_wall = 0.0                  # wall time it arrived
        self._period_s = 0.0                # sim time between the last two messages
        self._rate = 0.0
        self._speed = 0.0
        self._horizon = -float("inf")
        self.received = 0
        self.rejections = Rejections()
        self._follower = ClockFollower(ahead_s)
        self.poll_s = 0.002
        self._own_bus = bus is None
        self.bus = bus or Bus(options)
        self.bus.subscribe(keys.clock(swarm), self._on_clock)

    @property
    def rejected(self) -> int:
        return self.rejections.total

    def _on_clock(self, key: str, payload: bytes) -> None:
        c = receive(key, payload, Clock, self.rejections)
        if c is None:
            return
        now = self._wall()
        with self._lock:
            self.received += 1
            if not self._follower.offer(c.t, c.speed):
                self.rejections(key, "future", f"clock stamped t = {c.t:g} s")
                return
            if self._t is not None and c.t <= self._t:
                return                      # old or repeated (a paused world)
            if self._t is not None:
                self._period_s = c.t - self._t
            self._t, self._t_wall = c.t, now
            self._rate, self._speed = c.rate, c.speed

    def start_s(self) -> float | None:
        with self._lock:
            return self._t

    def horizon_s(self) -> float:
        with self._lock:
            if self._t is None:
                return -float("inf")
            h = self._t
            if self._speed > 0.0 and self._rate > 0.0:
                lead = self._rate * (self._wall() - self._t_wall)
                h += min(lead, self._period_s)
            self._horizon = max(self._horizon, h)
            return self._horizon

    def wait_hint_s(self, next_step_s: float) -> float:
        return 0.0 if self.horizon_s() >= next_step_s else self.poll_s

    def close(self) -> None:
        if self._own_bus:
            self.bus.close()
