"""Following the world's sim clock over Zenoh (``rdv uav-bridge --clock world``).

The world process publishes :class:`rdv.comms.messages.Clock` on ``rdv/<swarm>/clock``
(t = tick · dt, the requested speed, and the measured rate). :class:`WorldClockSubscriber`
keeps the latest one and is a :class:`rdv.uav_bridge.clock.SimClock`:
:meth:`~WorldClockSubscriber.horizon_s` is the sim time up to which the bridge may step
now, so the aircraft's sim time is the swarm's.

Between two clock messages (the world publishes them every few ticks) the horizon is
extrapolated at the measured rate, by at most one clock period, when the world runs
paced (speed > 0). In lockstep (speed 0) it is never extrapolated: the bridge never
steps past a time the world has published. The horizon never goes backwards.

Zenoh is reached only through :mod:`rdv.comms.session`; this module is imported only when
the option is used.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rdv.comms import codec, keys
from rdv.comms.messages import Clock
from rdv.comms.session import Bus, SessionOptions

__all__ = ["WorldClockSubscriber"]


class WorldClockSubscriber:
    """The latest world clock of one swarm, with a bounded extrapolation."""

    def __init__(self, swarm: str, options: SessionOptions, *, bus: Bus | None = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self._wall = wall
        self._lock = threading.Lock()
        self._t: float | None = None       # latest published sim time
        self._t_wall = 0.0                  # wall time it arrived
        self._period_s = 0.0                # sim time between the last two messages
        self._rate = 0.0
        self._speed = 0.0
        self._horizon = -float("inf")
        self.received = 0
        self.rejected = 0
        self.poll_s = 0.002
        self._own_bus = bus is None
        self.bus = bus or Bus(options)
        self.bus.subscribe(keys.clock(swarm), self._on_clock)

    def _on_clock(self, key: str, payload: bytes) -> None:
        try:
            c = codec.decode(payload, Clock)
        except codec.DecodeError:
            self.rejected += 1
            return
        now = self._wall()
        with self._lock:
            self.received += 1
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
