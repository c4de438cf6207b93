"""The vehicle's clock seen from the companion: TIMESYNC, and how old a fix is.

An autopilot stamps its telemetry with its time since boot (``time_boot_ms``). That time
orders its messages and tells how old each one is, but it is nobody else's time: two
vehicles booted a minute apart are a minute apart, and neither is the swarm's clock.
This module maps the vehicle's time onto the companion's own monotonic clock, so that a
fix's age is known and the agent can stamp it with the swarm's time of the moment it was
taken (``swarm time = now − age``).

The map comes from MAVLink's TIMESYNC exchange, as ArduPilot answers it
(``libraries/GCS_MAVLink/GCS_Common.cpp: GCS_MAVLINK::handle_timesync``, 4.6.2, and
checked on ArduPlane 4.6.2 SITL): the companion sends ``tc1 = 0`` and ``ts1`` = a stamp
of its own; the autopilot answers with ``tc1`` = its time since boot when the request
arrived, in ns (``timesync_receive_timestamp_ns``: ``micros64() · 1000``, the clock of
``time_boot_ms``) and ``ts1`` echoed. Taking ``tc1`` as the vehicle's time at the
midpoint of the round trip errs by at most half of it (2-7 ms on SITL's loopback).
ArduPilot also sends a request of its own every 10 s (``GCS_MAVLINK::update_send``:
``send_timesync``, ``tc1 = 0``): not an answer. Its GLOBAL_POSITION_INT carries
``millis()`` at the moment it is sent (``GCS_Common.cpp: send_global_position_int``), so
a fix's age is its time on the link.

:class:`VehicleClock` keeps the recent samples, takes the newest as the anchor and the
slope over the window as the vehicle clock's rate (1 for a real autopilot; K for a SITL
at ``--speedup K``, or for an emulator paced at K× real time), and forgets everything
when the vehicle's clock goes back (a reboot). Pure: the caller passes wall times
(``time.monotonic()``) and sends the requests.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

__all__ = ["MAX_AGE_S", "SyncSample", "VehicleClock"]

_REQUEST_PERIOD_S = 2.0         # wall s between requests
_FIRST_REQUESTS_S = 0.5         # ... while there are fewer than _MIN_SAMPLES
_MIN_SAMPLES = 3
_WINDOW = 8                     # samples kept (≈ 16 wall s)
_MIN_SPAN_S = 1.0               # wall span needed before a rate is estimated
_MAX_RTT_S = 1.0                # a slower answer is too vague to use
_MAX_OUTSTANDING = 16
MAX_AGE_S = 1.0                 # a fix older than this (wall s) is taken as this old


@dataclass(frozen=True, slots=True)
class SyncSample:
    """The vehicle's time ``vehicle_s`` at companion wall time ``wall_s`` (± rtt/2)."""

    wall_s: float
    vehicle_s: float
    rtt_s: float


class VehicleClock:
    """The map between one vehicle's time since boot and the companion's wall clock."""

    def __init__(self) -> None:
        self.samples: deque[SyncSample] = deque(maxlen=_WINDOW)
        self._outstanding: dict[int, float] = {}     # ts1 sent -> wall time sent
        self._next_request_s = -math.inf
        self._seq = 0
        self.resets = 0          # the vehicle's clock went back (a reboot)
        self.requests = 0
        self.answers = 0

    @property
    def synced(self) -> bool:
        return bool(self.samples)

    def request(self, wall_s: float) -> int | None:
        """The ``ts1`` of a TIMESYNC request to send now, or None when none is due."""
        if wall_s < self._next_request_s:
            return None
        few = len(self.samples) < _MIN_SAMPLES
        self._next_request_s = wall_s + (_FIRST_REQUESTS_S if few else _REQUEST_PERIOD_S)
        self._seq += 1
        ts1 = int(wall_s * 1e9) * 64 + (self._seq & 63)     # unique even within a ns
        if len(self._outstanding) >= _MAX_OUTSTANDING:
            self._outstanding.pop(next(iter(self._outstanding)))
        self._outstanding[ts1] = wall_s
        self.requests += 1
        return ts1

    def on_timesync(self, tc1_ns: int, ts1: int, wall_s: float) -> bool:
        """Take one received TIMESYNC; True if it answered a request of ours."""
        if tc1_ns <= 0:
            return False                       # a request of the vehicle's, or junk
        sent = self._outstanding.get(ts1)
        if sent is None or not sent <= wall_s:
            return False
        del self._outstanding[ts1]
        rtt = wall_s - sent
        if rtt > _MAX_RTT_S:
            return False
        sample = SyncSample(wall_s=(sent + wall_s) / 2.0, vehicle_s=tc1_ns * 1e-9, rtt_s=rtt)
        if self.samples and sample.vehicle_s < self.samples[-1].vehicle_s:
            self.samples.clear()               # its clock went back: a reboot
            self.resets += 1
        self.samples.append(sample)
        self.answers += 1
        return True

    @property
    def rate(self) -> float:
        """Vehicle seconds per wall second over the window (1 until it spans a second)."""
        if len(self.samples) < 2:
            return 1.0
        a, b = self.samples[0], self.samples[-1]
        span = b.wall_s - a.wall_s
        if span < _MIN_SPAN_S:
            return 1.0
        r = (b.vehicle_s - a.vehicle_s) / span
        return min(max(r, 1e-3), 1e4)

    def wall_of(self, vehicle_s: float, now_wall_s: float) -> float:
        """The wall time at which the vehicle's clock read ``vehicle_s`` (a telemetry
        stamp received by ``now_wall_s``): never after ``now_wall_s`` nor more than
        MAX_AGE_S before it (ArduPilot sends its telemetry as it is made: an older one
        means a wrong map, e.g. answers forged on the link, and must not move the stamps
        far); ``now_wall_s`` itself before the first sample (the age is then 0)."""
        if not self.samples:
            return now_wall_s
        anchor = self.samples[-1]
        at = anchor.wall_s + (vehicle_s - anchor.vehicle_s) / self.rate
        return min(now_wall_s, max(now_wall_s - MAX_AGE_S, at))

    def vehicle_now(self, now_wall_s: float) -> float | None:
        """The vehicle's clock now, as far as the samples tell (None before one)."""
        if not self.samples:
            return None
        anchor = self.samples[-1]
        return anchor.vehicle_s + (now_wall_s - anchor.wall_s) * self.rate
