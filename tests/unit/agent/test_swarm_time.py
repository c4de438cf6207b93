"""The swarm's time for an agent with an autopilot (rdv.agent.swarm_time): the world's
clock extrapolated between its messages, else the agent's own, and which of the two."""

from __future__ import annotations

import pytest

from rdv.agent.swarm_time import OWN_EPOCH_UNIX_S, SwarmClock

pytestmark = pytest.mark.unit


class Wall:
    def __init__(self) -> None:
        self.mono = 1000.0
        self.unix = 1.78e9

    def advance(self, s: float) -> None:
        self.mono += s
        self.unix += s


def clock(wall: Wall, grace: float = 3.0) -> SwarmClock:
    return SwarmClock(grace_wall_s=grace, realtime=lambda: wall.unix,
                      monotonic=lambda: wall.mono)


def test_nothing_until_listening_and_the_grace_passed_then_the_own_clock():
    w = Wall()
    c = clock(w)
    assert c.source is None and c.at(w.mono) is None
    c.listening(w.mono)
    w.advance(2.9)
    assert c.at(w.mono) is None
    w.advance(0.2)
    assert c.source == "own"
    # Real time since 2015-01-01, at the wall time asked for (0.4 s ago here).
    assert c.at(w.mono - 0.4) == pytest.approx(w.unix - OWN_EPOCH_UNIX_S - 0.4)


def test_a_world_that_is_up_is_waited_for_and_its_clock_used():
    w = Wall()
    c = clock(w)
    c.listening(w.mono)
    c.world_alive = True                 # its token, before its clock (it waits for quorum)
    w.advance(10.0)
    assert c.source is None and c.at(w.mono) is None
    c.on_world_clock(70.0, speed=8.0, rate=7.9, wall_s=w.mono)
    c.on_world_clock(70.2, speed=8.0, rate=7.9, wall_s=w.mono + 0.025)
    assert c.source == "world"
    # Extrapolated at the measured rate between messages ...
    assert c.at(w.mono + 0.025 + 0.01) == pytest.approx(70.2 + 0.079)
    # ... and backwards for a fix taken before the newest message,
    assert c.at(w.mono) == pytest.approx(70.2 - 7.9 * 0.025)
    # ... but never further past it than a clock period, or 50 ms of wall time at its rate
    # if longer (a silent world freezes it).
    assert c.at(w.mono + 5.0) == pytest.approx(70.2 + 0.05 * 7.9)


def test_lockstep_does_not_extrapolate_and_old_clocks_are_ignored():
    w = Wall()
    c = clock(w)
    c.on_world_clock(12.0, speed=0.0, rate=0.0, wall_s=w.mono)
    assert c.at(w.mono + 3.0) == 12.0
    c.on_world_clock(11.0, speed=0.0, rate=0.0, wall_s=w.mono + 1.0)
    assert c.at(w.mono + 3.0) == 12.0


def test_the_own_clock_gives_way_to_a_world_that_appears():
    w = Wall()
    c = clock(w)
    c.listening(w.mono)
    w.advance(5.0)
    assert c.source == "own"
    c.world_alive = True
    assert c.source is None              # a world is up: wait for its clock
    c.on_world_clock(3.0, speed=1.0, rate=0.0, wall_s=w.mono)
    assert c.source == "world" and c.at(w.mono) == 3.0
    c.world_alive = False                # gone: its last clock, frozen
    assert c.source == "world" and c.at(w.mono + 60.0) == pytest.approx(3.05)
