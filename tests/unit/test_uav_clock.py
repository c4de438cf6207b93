"""Sim clocks (uav_bridge.clock) with a fake wall clock."""

from __future__ import annotations

import math

import pytest

from uav_bridge.clock import FollowedClock, PacedClock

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
