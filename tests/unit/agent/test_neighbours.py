"""The neighbour table: newest beacon per sender, staleness in sim time, departures."""

from __future__ import annotations

import numpy as np
import pytest

from rdv.agent.neighbours import NeighbourTable
from rdv.comms.messages import Beacon

pytestmark = pytest.mark.unit


def b(src, t, seq=None, pos=(0.0, 0.0)):
    return Beacon(src=src, seq=int(t * 10) if seq is None else seq, t=t,
                  kind="single_integrator", position=pos, velocity=(0.0, 0.0), heading=None,
                  wall_ns=0)


def test_keeps_the_newest_beacon_and_refuses_reordered_ones():
    tab = NeighbourTable(0, stale_s=2.0)
    assert tab.offer(b(1, 1.0, pos=(1.0, 0.0))) == "new"
    assert tab.offer(b(1, 1.2, pos=(2.0, 0.0))) == "updated"
    assert tab.offer(b(1, 1.1, pos=(9.0, 0.0))) == "outdated"     # late, reordered
    assert tab.offer(b(1, 1.2, pos=(9.0, 0.0))) == "outdated"     # a duplicate
    assert tab.get(1).position == (2.0, 0.0)
    assert tab.offer(b(0, 5.0)) == "self"
    assert len(tab) == 1


def test_staleness_is_in_sim_time():
    tab = NeighbourTable(0, stale_s=1.0)
    tab.offer(b(1, 1.0))
    tab.offer(b(2, 1.5))
    assert tab.expire(1.9) == []
    assert tab.expire(2.1) == [1]          # 1.1 s old
    assert tab.ids() == (2,)
    assert tab.expire(100.0) == [2]


def test_staleness_counts_from_the_arrival_not_the_stamp():
    """A beacon delayed by 2 s (the paper's delayed case) is news until stale_s after it
    arrived: delay is not death."""
    tab = NeighbourTable(0, stale_s=1.0)
    assert tab.offer(b(1, 5.0, pos=(1.0, 0.0)), arrived_t=7.0) == "new"
    assert tab.arrived(1) == 7.0
    assert tab.expire(7.9) == [] and tab.get(1).position == (1.0, 0.0)
    tab.offer(b(1, 5.5), arrived_t=7.5)                  # the next one refreshes it
    assert tab.expire(8.4) == []
    assert tab.offer(b(1, 5.2), arrived_t=8.45) == "outdated"   # reordered: no refresh
    assert tab.expire(8.6) == [1] and tab.arrived(1) is None
    tab.offer(b(2, 9.0), arrived_t=None)                 # no clock yet: its stamp
    tab.cap_arrivals(3.0)
    assert tab.arrived(2) == 3.0


def test_departure_drops_at_once_and_refuses_stragglers():
    tab = NeighbourTable(0, stale_s=5.0)
    tab.offer(b(3, 2.0))
    assert tab.depart(3, now_t=2.5)
    assert 3 not in tab
    assert tab.offer(b(3, 2.4)) == "departed"          # still in flight when it left
    assert tab.offer(b(3, 3.0)) == "new"               # it came back (restarted)
    assert not tab.depart(9, now_t=1.0)


def test_snapshot_shapes_and_order():
    tab = NeighbourTable(0, stale_s=5.0)
    ids, pos = tab.snapshot(2)
    assert ids.shape == (0,) and pos.shape == (0, 2)
    tab.offer(b(5, 1.0, pos=(5.0, 0.5)))
    tab.offer(b(2, 1.0, pos=(2.0, 0.5)))
    ids, pos = tab.snapshot(2)
    assert ids.tolist() == [2, 5]
    np.testing.assert_array_equal(pos, [[2.0, 0.5], [5.0, 0.5]])


def test_stale_must_be_positive():
    with pytest.raises(ValueError):
        NeighbourTable(0, stale_s=0.0)
