"""rdv up takes only valid messages: the orbit criterion only the scenario's aircraft's
own beacons, statuses only of this build's version, nothing stamped ahead of the world
clock it follows (a bad one is counted by reason, never a crash of the launcher)."""

from __future__ import annotations

import msgpack
import pytest

from rdv.comms import codec, keys
from rdv.comms.inbox import Inbox
from rdv.comms.messages import WORLD_ID, AgentStatus, Beacon, Clock
from rdv.deploy.up import _Events
from rdv.scenario import load_scenario

pytestmark = pytest.mark.unit


def _beacon(src: int, t: float, position: tuple[float, ...]) -> Beacon:
    return Beacon(src=src, seq=0, t=t, kind="fixed_wing", position=position,
                  velocity=tuple(0.0 for _ in position), heading=None, wall_ns=0)


def _clock(t: float) -> bytes:
    return codec.encode(Clock(src=WORLD_ID, seq=0, t=t, tick=round(t * 100), dt=0.01,
                              speed=8.0, rate=8.0, wall_ns=0))


def _events(scenario: str) -> tuple[_Events, Inbox]:
    inbox = Inbox(stop_signals=False)
    return _Events(load_scenario(scenario), inbox), inbox


def test_only_the_aircrafts_own_well_formed_beacons_are_kept():
    ev, inbox = _events("aircraft")
    assert ev.scn.vehicle_ids == frozenset({1, 2, 3, 4}) and ev.scn.dim == 3
    clock = inbox.messages(Clock, ev.on_clock)
    for t in (0.5, 1.0):
        clock(keys.clock("s"), _clock(t))
    on_beacon = inbox.messages(Beacon, ev.on_beacon)
    cases = [
        (1, _beacon(1, 1.0, (0.0, 0.0, 600.0))),        # good
        (2, _beacon(2, 1.0, (5.0, 5.0))),               # 2-D in a 3-D swarm
        (3, _beacon(4, 1.0, (1.0, 1.0, 700.0))),        # someone else's key
        (7, _beacon(7, 1.0, (0.0, 0.0, 0.0))),          # not an aircraft
        (3, _beacon(3, 1e6, (0.0, 0.0, 800.0))),        # absurdly far ahead
    ]
    for key_id, b in cases:
        on_beacon(keys.beacon("s", key_id), codec.encode(b))
    inbox.drain()
    assert set(ev.st.beacons) == {1}
    assert inbox.rejections.by_reason == {"dimension": 1, "src": 1, "sender": 1, "future": 1}


def test_a_status_of_another_message_version_is_counted_not_used():
    """A host on another build sends statuses of another version: rdv up refuses and
    counts them (its summary reports them) rather than crash or use them."""
    ev, inbox = _events("ten")
    old = msgpack.packb({"T": "status", "v": 1, "src": 3, "seq": 0, "t": 1.0})
    inbox.messages(AgentStatus, ev.on_status)(keys.status("s", 3), old)
    inbox.drain()
    assert inbox.rejections.by_reason == {"version": 1} and ev.st.statuses == {}


def test_one_forged_clock_cannot_end_the_run():
    """A clock stamped t = 1e9 once ended the run (timeout); it is refused now, and the
    genuine clock goes on."""
    ev, inbox = _events("ten")
    clock = inbox.messages(Clock, ev.on_clock)
    for t in (0.1, 1e9, 0.2):
        clock(keys.clock("s"), _clock(t))
    inbox.drain()
    assert ev.st.t == 0.2 and inbox.rejections.by_reason == {"future": 1}
