"""Sim-time conventions shared by every process, and the world's real-time pacer.

The world owns the clock: sim time is ``t = tick · dt`` with an integer tick, so time
never drifts by accumulated rounding. Everyone else reads sim time from the messages the
world sends (odometry, clock); every delay, timeout and staleness is in sim seconds.

``Pacer`` maps ticks to wall-clock deadlines for ``--speed K`` (K sim seconds per wall
second). It is pure arithmetic over a wall time the caller passes in.

(How far a vehicle's flight model may run, on its own pace or following this clock over
Zenoh, is the bridge's business: :mod:`rdv.uav_bridge.clock`.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Pacer", "due_tick", "tick_time"]


def tick_time(tick: int, dt_s: float) -> float:
    """Sim time of ``tick``, seconds."""
    return tick * dt_s


def due_tick(t_s: float, dt_s: float) -> int:
    """The first tick whose time is ≥ t_s (within a millionth of a step)."""
    return max(0, math.ceil(t_s / dt_s - 1e-6))


@dataclass
class Pacer:
    """Wall-clock pacing of ticks at ``speed`` sim seconds per wall second.

    ``deadline(tick)`` is the wall time at which ``tick`` is due. If the caller falls
    more than ``max_lag_s`` behind, ``rebase`` moves the origin so the clock does not
    sprint to catch up (the lag is counted in ``slips``).
    """

    speed: float
    dt_s: float
    origin_wall_s: float
    origin_tick: int = 0
    max_lag_s: float = 0.25
    slips: int = 0

    def deadline(self, tick: int) -> float:
        return self.origin_wall_s + (tick - self.origin_tick) * self.dt_s / self.speed

    def rebase_if_late(self, tick: int, now_wall_s: float) -> bool:
        """If ``tick`` is overdue by more than max_lag_s, re-anchor at (tick, now)."""
        if now_wall_s - self.deadline(tick) > self.max_lag_s:
            self.origin_wall_s, self.origin_tick = now_wall_s, tick
            self.slips += 1
            return True
        return False
