"""Sim time on the world's tick grid, and the world's wall-clock pacer (rdv/comms/clock.py)."""

from __future__ import annotations

import pytest

from rdv.comms.clock import Pacer, due_tick, tick_time

pytestmark = pytest.mark.unit


def test_ticks_and_times():
    assert tick_time(250, 0.01) == pytest.approx(2.5)
    assert due_tick(2.5, 0.01) == 250                    # on the grid
    assert due_tick(2.5 + 1e-12, 0.01) == 250            # within a millionth of a step
    assert due_tick(2.501, 0.01) == 251                  # the first tick at or after
    assert due_tick(-1.0, 0.01) == 0


def test_pacer_deadlines_and_slips():
    p = Pacer(speed=2.0, dt_s=0.01, origin_wall_s=100.0)
    assert p.deadline(200) == pytest.approx(101.0)       # 2 sim s at 2x: 1 wall s
    assert not p.rebase_if_late(200, 101.2)              # 0.2 s late: within max_lag
    assert p.rebase_if_late(200, 101.5) and p.slips == 1
    assert p.deadline(200) == pytest.approx(101.5)       # re-anchored, no sprint
    assert p.deadline(400) == pytest.approx(102.5)
