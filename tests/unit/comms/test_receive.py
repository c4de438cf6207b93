"""The receive side's rules (comms.receive) and the typed inbox (comms.inbox): the owner
check, rejection counts by reason and key, the clock no stamp can pin, and the inbox's
handlers, stop requests and parent check."""

from __future__ import annotations

import logging
import os
import signal

import pytest

from rdv.comms import codec, keys
from rdv.comms.inbox import Inbox
from rdv.comms.messages import MAX_REJECTION_SOURCES, WORLD_ID, Beacon, Clock
from rdv.comms.receive import (
    OTHER_SOURCES,
    WALL_LAG_S,
    ClockFollower,
    Rejections,
    future_bound_s,
    receive,
)

pytestmark = pytest.mark.unit


def beacon(src: int, t: float = 1.0) -> bytes:
    return codec.encode(Beacon(src=src, seq=0, t=t, kind="single_integrator",
                               position=(1.0, 2.0), velocity=(0.0, 0.0), heading=None,
                               wall_ns=0))


def test_receive_checks_the_owner_of_the_key():
    rej = Rejections()
    assert receive(keys.beacon("s", 3), beacon(3), Beacon, rej).src == 3
    assert receive(keys.beacon("s", 4), beacon(3), Beacon, rej) is None      # not 4's
    assert receive(keys.clock("s"), beacon(3), Beacon, rej) is None          # world's key
    assert receive("rdv/s/elsewhere/x", beacon(3), Beacon, rej) is None      # no owner
    assert receive(keys.beacon("s", 3), b"\x91\x01", Beacon, rej) is None
    assert rej.by_reason == {"src": 3, "malformed": 1} and rej.total == 4
    assert rej.by_source[keys.beacon("s", 4)] == 1
    world = codec.encode(Clock(src=WORLD_ID, seq=0, t=0.0, tick=0, dt=0.01, speed=0.0,
                               rate=0.0, wall_ns=0))
    assert receive(keys.clock("s"), world, Clock, rej) is not None


def test_rejections_are_bounded_and_logged_once_per_key(caplog):
    rej = Rejections(logging.getLogger("t"), "bad beacon")
    with caplog.at_level(logging.WARNING):
        for k in range(MAX_REJECTION_SOURCES + 50):
            rej(f"rdv/s/agent/{k}/beacon", "field")
            rej(f"rdv/s/agent/{k}/beacon", "field")
        rej("rdv/s/agent/" + "x" * 10_000 + "/beacon", "src")
    assert rej.total == 2 * (MAX_REJECTION_SOURCES + 50) + 1
    assert len(rej.by_source) == MAX_REJECTION_SOURCES + 1
    assert rej.by_source[OTHER_SOURCES] == 2 * 50 + 1
    assert len([r for r in caplog.records if "bad beacon from" in r.message]) == \
        MAX_REJECTION_SOURCES + 1
    counts = rej.counts()          # what goes into a status: it must encode
    assert counts.total == rej.total and counts.reasons() == {"field": rej.total - 1, "src": 1}
    assert max(len(k) for k in counts.sources()) <= 256


def test_the_clock_follower_cannot_be_pinned_by_one_stamp():
    c = ClockFollower(1.0, start_s=0.0)
    assert c.offer(0.1) and c.offer(0.5) and c.t == 0.5
    assert c.offer(0.2) and c.t == 0.5              # an older stamp: fine, no step back
    assert not c.offer(1e9) and c.t == 0.5          # forged: refused
    assert c.offer(0.6) and c.t == 0.6
    assert not c.offer(30.0)                         # a real jump (messages lost) ...
    assert c.offer(30.1) and c.t == 30.1             # ... confirmed by the next one
    assert c.ahead(31.2) and not c.ahead(31.0)
    first = ClockFollower(1.0)                       # no start: the first is taken
    assert not first.ahead(1e9) and first.offer(500.0) and first.t == 500.0
    with pytest.raises(ValueError):
        ClockFollower(0.0)


def test_in_a_fast_paced_run_the_bound_carries_half_a_wall_second():
    c = ClockFollower(1.0, start_s=0.0)
    assert c.offer(0.1, speed=8.0) and c.bound_s == pytest.approx(1.0 + 8.0 * WALL_LAG_S)
    assert not c.ahead(4.0) and c.ahead(5.2)
    assert c.offer(0.2, speed=0.0) and c.bound_s == 1.0          # lockstep: none
    assert not c.offer(50.0, speed=1e6) and c.speed == 0.0        # a refused one says nothing


def test_the_future_bound_comes_from_the_scenario():
    assert future_bound_s(0.1) == 1.0                        # 10 Hz: 1 s
    assert future_bound_s(0.5, 0.1) == pytest.approx(2.7)    # 2 Hz: five periods and two clocks


def test_inbox_handlers_see_only_valid_messages_from_the_owner():
    inbox = Inbox(stop_signals=False)
    got = []
    cb = inbox.messages(Beacon, lambda key, msg: got.append((key, msg.src)))
    raw = inbox.raw(lambda key, payload: got.append((key, payload)))
    cb(keys.beacon("s", 3), beacon(3))
    cb(keys.beacon("s", 3), beacon(4))               # posing as 3
    cb(keys.beacon("s", 3), b"garbage")
    raw("rdv/s/agent/3/alive", True)
    assert got == []                                  # nothing runs until drained
    assert inbox.drain() == 4
    assert got == [(keys.beacon("s", 3), 3), ("rdv/s/agent/3/alive", True)]
    assert inbox.rejections.by_reason == {"src": 1, "malformed": 1}


def test_inbox_drain_budget_and_stop():
    inbox = Inbox(stop_signals=False)
    seen = []
    cb = inbox.raw(lambda key, payload: seen.append(payload))
    for k in range(10):
        cb("k", k)
    assert inbox.drain(max_items=3) == 3 and seen == [0, 1, 2]
    inbox.stop("enough")
    inbox.stop("twice")
    assert inbox.drain() == 9 and seen == list(range(10))
    assert inbox.stopped and inbox.stop_reason == "enough" and inbox.stop_requests == 2
    assert inbox.drain(timeout_s=0.01) == 0


def test_inbox_turns_signals_into_a_stop_and_notices_a_dead_parent():
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        inbox = Inbox(stop_signals=True)
        os.kill(os.getpid(), signal.SIGTERM)
        inbox.drain(timeout_s=5.0)
        assert inbox.stop_reason == "SIGTERM"
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    orphan = Inbox(parent_pid=os.getppid() + 12345, stop_signals=False)
    orphan.check_parent(now=1e18)
    assert orphan.stop_reason == "parent exited"
