"""rdv up takes only well-formed messages: the orbit criterion only the scenario's
aircraft's own beacons, and statuses only of this build's version (a bad one is
counted, never a crash of the launcher)."""

from __future__ import annotations

import queue

import msgpack
import pytest

from rdv.comms import codec, keys
from rdv.comms.messages import Beacon, Clock
from rdv.deploy.up import _BEACON, _STATUS, _pump, _State
from rdv.scenario import load_scenario

pytestmark = pytest.mark.unit


def _beacon(src: int, t: float, position: tuple[float, ...]) -> Beacon:
    return Beacon(src=src, seq=0, t=t, kind="fixed_wing", position=position,
                  velocity=tuple(0.0 for _ in position), heading=None, wall_ns=0)


def test_only_the_aircrafts_own_well_formed_beacons_are_kept():
    scn = load_scenario("aircraft")
    assert scn.vehicle_ids == frozenset({1, 2, 3, 4}) and scn.dim == 3
    st = _State()
    st.clock = Clock(src=-1, seq=0, t=10.0, tick=1000, dt=0.01, speed=8.0, rate=8.0, wall_ns=0)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    cases = [
        (1, _beacon(1, 10.0, (0.0, 0.0, 600.0))),       # good
        (2, _beacon(2, 10.0, (5.0, 5.0))),              # 2-D in a 3-D swarm
        (3, _beacon(4, 10.0, (1.0, 1.0, 700.0))),       # someone else's key
        (7, _beacon(7, 10.0, (0.0, 0.0, 0.0))),         # not an aircraft
        (3, _beacon(3, 1e6, (0.0, 0.0, 800.0))),        # absurdly far ahead
    ]
    for key_id, b in cases:
        inbox.put((_BEACON, keys.beacon("s", key_id), codec.encode(b)))
    _pump(inbox, st, scn, 0.0)
    assert set(st.beacons) == {1}
    assert st.bad == 4


def test_a_status_of_another_message_version_is_counted_not_used():
    """A host on another build sends statuses of another version: rdv up rejects and
    counts them (its summary reports rejected_messages) rather than crash or use them."""
    st = _State()
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    old = msgpack.packb({"T": "status", "v": 1, "src": 3, "seq": 0, "t": 1.0})
    inbox.put((_STATUS, keys.status("s", 3), old))
    _pump(inbox, st, load_scenario("ten"), 0.0)
    assert st.bad == 1 and st.statuses == {}
