"""The swarm's time, for an agent whose body has a clock of its own (an autopilot).

Beacons, statuses and commands are stamped in the swarm's time: every receiver measures
"too far ahead" (reason ``future``) and staleness against it. An autopilot's time since
boot is not it (a real one booted 138 s ago while the world's clock read 70 s: every
beacon refused), so the fixed-wing agent stamps each fix with :meth:`SwarmClock.at` the
wall time it was taken (:class:`rdv.mavlink.timesync.VehicleClock`: now − its age).

* **Where there is a world** (its ``rdv/<swarm>/clock`` is heard): the world's clock,
  t = t_k + rate · (wall − wall_k) from the newest clock message k (t_k, its measured
  ``rate``, or its requested ``speed`` before a rate is known; 0 in lockstep), and ahead
  of it by at most one clock period, or 50 ms of wall time at its rate if that is longer
  (so a silent world freezes the stamps instead of running them ahead of everyone's
  bound). Only clock messages the agent's core accepted
  (:meth:`rdv.agent.core.AgentCore.on_clock`) are offered.
* **Else** the agent's own clock: the system's real-time clock, counted from MAVLink's
  signing epoch (2015-01-01 UTC), so that agents on hosts whose clocks agree (NTP, GPS
  time) share it, whatever their start or their vehicles' boot times. Sim time is real
  time then.
* **Which**: the world's clock once one is heard, from then on. Before that, none while
  a world's liveliness token is up (it holds its clock until its quorum joined), nor
  during ``grace_wall_s`` after the agent started listening (:meth:`listening`), in
  which a present world's token is reported; then the own clock. (:meth:`at` is None
  while there is none.)

Pure: wall times are ``time.monotonic()`` values passed in; the real-time clock is read
through ``realtime`` (``time.time``) only for the own clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["OWN_EPOCH_UNIX_S", "SwarmClock"]

OWN_EPOCH_UNIX_S = 1420070400.0     # 2015-01-01 UTC (MAVLink 2 signing's epoch)
_MIN_LEAD_S = 0.05                  # the least lead allowed past the newest clock message


class SwarmClock:
    """The swarm's time at a wall time (see the module docstring)."""

    def __init__(self, *, grace_wall_s: float = 3.0,
                 realtime: Callable[[], float] = time.time,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.grace_wall_s = grace_wall_s
        self._decide_at = float("inf")
        self._realtime, self._monotonic = realtime, monotonic
        self.world = False            # a world's clock was heard
        self.world_alive = False      # a world's liveliness token is up
        self._t = 0.0                 # the newest clock message: sim time ...
        self._wall = 0.0              # ... its arrival (wall)
        self._rate = 0.0              # sim s per wall s
        self._period_s = 0.0          # sim s between the last two messages

    def listening(self, wall_s: float) -> None:
        """The agent subscribed to the world's clock and liveliness at ``wall_s``."""
        self._decide_at = min(self._decide_at, wall_s + self.grace_wall_s)

    @property
    def source(self) -> str | None:
        """"world", "own", or None while there is none (see the module docstring)."""
        if self.world:
            return "world"
        if self.world_alive or self._monotonic() < self._decide_at:
            return None
        return "own"

    def on_world_clock(self, t_s: float, speed: float, rate: float, wall_s: float) -> None:
        """A world clock message the agent accepted: sim time ``t_s``, requested ``speed``
        and measured ``rate`` (sim s per wall s), arrived at ``wall_s``."""
        if self.world and t_s <= self._t:
            return                    # old or repeated (a paused world)
        if self.world:
            self._period_s = t_s - self._t
        self.world = True
        self._t, self._wall = t_s, wall_s
        self._rate = rate if rate > 0.0 else speed

    def at(self, wall_s: float) -> float | None:
        """The swarm's time at wall time ``wall_s`` (None: not decided yet)."""
        source = self.source
        if source == "world":
            lead = self._rate * (wall_s - self._wall)
            lead = min(lead, max(self._period_s, _MIN_LEAD_S * self._rate))
            return max(0.0, self._t + lead)
        if source is None:
            return None
        now_wall = self._monotonic()
        return self._realtime() - OWN_EPOCH_UNIX_S - (now_wall - wall_s)
