"""Sim clocks (uav_bridge.clock) with a fake wall clock."""

from __future__ import annotations

import math

import pytest

from rdv.uav_bridge.clock import FollowedClock, PacedClock

pytestmark = pytest.mark.unit


class FakeWall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_real_time_and_k_times() -> None:
    wall = FakeWall()
    c = PacedClock(1.0, wall=wall)
    assert c.start_s() == 0.0
    wall.t += 0.25
    assert c.horizon_s() == pytest.approx(0.25)
    assert c.wait_hint_s(0.3) == pytest.approx(0.05)
    k = PacedClock(20.0, wall=wall)
    wall.t += 0.1
    assert k.horizon_s() == pytest.approx(2.0)
    assert k.wait_hint_s(2.5) == pytest.approx(0.025)


def test_unpaced() -> None:
    c = PacedClock(0.0, wall=FakeWall())
    assert c.horizon_s() == math.inf
    assert c.wait_hint_s(1e9) == 0.0


def test_slips_instead_of_sprinting() -> None:
    wall = FakeWall()
    c = PacedClock(1.0, wall=wall, max_lag_s=0.5)
    wall.t += 10.0                      # stalled for 10 s
    assert c.wait_hint_s(0.01) == 0.0
    assert c.slips == 1
    # Re-anchored: the step at 0.01 is now due, the next ones come at real time again.
    assert c.horizon_s() == pytest.approx(0.01)
    assert c.wait_hint_s(0.02) == pytest.approx(0.01)


def test_bad_speed() -> None:
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            PacedClock(bad)


def test_followed_clock_never_runs_ahead() -> None:
    latest: list[float | None] = [None]
    c = FollowedClock(lambda: latest[0])
    assert c.start_s() is None
    assert c.horizon_s() == -math.inf
    assert c.wait_hint_s(0.0) > 0
    latest[0] = 12.5
    assert c.start_s() == 12.5
    assert c.horizon_s() == 12.5
    assert c.wait_hint_s(12.5) == 0.0
    assert c.wait_hint_s(12.6) > 0


class FakeBus:
    def __init__(self) -> None:
        self.callbacks: dict[str, object] = {}

    def subscribe(self, key: str, callback) -> None:  # type: ignore[no-untyped-def]
        self.callbacks[key] = callback


def test_world_clock_subscriber() -> None:
    import time as _time

    from rdv.comms import codec, keys
    from rdv.comms.messages import WORLD_ID, Clock
    from rdv.uav_bridge.clock import WorldClockSubscriber

    wall = FakeWall()
    bus = FakeBus()
    sub = WorldClockSubscriber("s", None, bus=bus, wall=wall)  # type: ignore[arg-type]
    cb = bus.callbacks[keys.clock("s")]

    def tick(t: float, speed: float, rate: float) -> None:
        cb(keys.clock("s"), codec.encode(Clock(src=WORLD_ID, seq=1, t=t, tick=0, dt=0.1,
                                               speed=speed, rate=rate,
                                               wall_ns=_time.time_ns())))

    assert sub.start_s() is None and sub.horizon_s() == -math.inf
    assert sub.wait_hint_s(0.0) > 0
    tick(5.0, 0.0, 0.0)                    # lockstep: never extrapolated
    wall.t += 1.0
    assert sub.start_s() == 5.0 and sub.horizon_s() == 5.0
    assert sub.wait_hint_s(5.0) == 0.0 and sub.wait_hint_s(5.01) > 0
    tick(5.5, 2.0, 2.0)                    # paced at 2×, period 0.5 s
    wall.t += 0.1
    assert sub.horizon_s() == pytest.approx(5.7)
    wall.t += 10.0
    assert sub.horizon_s() == pytest.approx(6.0)   # at most one period ahead
    tick(5.2, 2.0, 2.0)                    # stale message: ignored, no going back
    assert sub.horizon_s() == pytest.approx(6.0)
    cb(keys.clock("s"), b"\x00garbage")
    assert sub.rejected == 1
    tick(1e9, 2.0, 2.0)                    # one forged stamp: refused, the bridge holds
    assert sub.rejected == 2 and sub.horizon_s() == pytest.approx(6.0)
    tick(6.0, 2.0, 2.0)
    wall.t += 0.1
    assert sub.horizon_s() == pytest.approx(6.2)
    sub.close()
