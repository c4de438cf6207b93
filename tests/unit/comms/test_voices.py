"""One identity, one voice (rdv.comms.voices): the router's sessions per certificate, and a
receiver's watch over each sender's beacon sequence."""

from __future__ import annotations

import pytest

from rdv.comms.voices import VOICE_WINDOW_S, ConflictLog, SessionVoices, VoiceWatch

pytestmark = pytest.mark.unit


def test_two_sessions_with_one_agent_certificate_are_two_voices_until_one_goes():
    v = SessionVoices("s1")
    assert not v.link("z1", "rdv/s1/agent/3", True)
    assert not v.link("z2", "rdv/s1/agent/4", True)
    assert v.conflicted() == {}
    assert v.link("z3", "rdv/s1/agent/3", True)           # the thief's session
    assert v.conflicted() == {3: 2}
    assert v.link("z4", "rdv/s1/agent/3", True)             # counts change: 2 -> 3
    assert v.conflicted() == {3: 3}
    v.link("z4", "rdv/s1/agent/3", False)
    assert v.link("z1", "rdv/s1/agent/3", False)          # one voice is left
    assert v.conflicted() == {}


def test_a_group_certificate_speaks_for_each_of_its_agents():
    v = SessionVoices("s1")
    v.link("a", "rdv/s1/agent/5-9", True)
    v.link("b", "rdv/s1/agent/7", True)
    assert v.conflicted() == {7: 2}


def test_roles_that_speak_for_no_agent_are_not_counted():
    v = SessionVoices("s1")
    for zid, cn in (("m1", "rdv/s1/monitor"), ("m2", "rdv/s1/monitor"), ("t1", None),
                    ("t2", None), ("o1", "rdv/s2/agent/3"), ("o2", "rdv/s2/agent/3"),
                    ("j1", "junk"), ("j2", "junk"), ("w", "rdv/s1/world")):
        v.link(zid, cn, True)
    assert v.conflicted() == {}


def test_one_back_step_is_a_restart_two_are_two_voices():
    w = VoiceWatch(window_s=10.0)
    assert not w.back_step(3, 1.0)            # a restarted sender, or one stray replay
    assert 3 not in w and w.conflicted == frozenset()
    assert w.back_step(3, 1.2)                # and again: a second stream
    assert 3 in w and w.signals(3) == ("sequence",)
    assert not w.back_step(3, 1.3)            # already conflicted: not new
    assert w.expire(11.0) == frozenset()      # evidence 9.7 s old: still conflicted
    assert w.expire(11.4) == {3}              # quiet for a window: one voice again
    assert 3 not in w


def test_back_steps_further_apart_than_the_window_are_not_two_voices():
    w = VoiceWatch(window_s=10.0)
    assert not w.back_step(3, 1.0)
    assert not w.back_step(3, 11.5)
    assert 3 not in w


def test_a_departure_forgets_the_sequence_evidence():
    w = VoiceWatch()
    w.back_step(3, 1.0)
    w.back_step(3, 1.1)
    assert w.depart(3) and 3 not in w
    assert not w.back_step(3, 1.2)            # the restarted agent's first back step


def test_the_router_report_is_the_routers_set_now():
    w = VoiceWatch()
    assert w.router_report([3, 5]) == ({3, 5}, frozenset())
    assert w.signals(3) == ("router",)
    w.back_step(5, 1.0)
    w.back_step(5, 1.1)
    assert w.signals(5) == ("router", "sequence")
    assert w.router_report([5]) == (frozenset(), {3})
    assert w.router_report([]) == (frozenset(), frozenset())   # 5: still by sequence
    assert w.depart(5)                        # its departure ends the sequence evidence
    assert w.conflicted == frozenset()
    w.router_report([7])
    assert not w.depart(7) and 7 in w         # the router's word outlasts a departure


def test_the_window_must_be_positive():
    with pytest.raises(ValueError):
        VoiceWatch(window_s=0.0)
    assert VOICE_WINDOW_S > 0


def _status(src, conflicted, t=1.0, final=False):
    from rdv.comms.impairment import ImpairmentConfig
    from rdv.comms.messages import AgentStatus, Rejections

    return AgentStatus(src=src, seq=0, t=t, kind="single_integrator", sent=0, received=0,
                       dropped_loss=0, dropped_range=0, rejected=0, outdated=0, expired=0,
                       missed_beacons=0, missed_odometry=0, table=(), neighbours=(),
                       latency_p50_ms=None, latency_p99_ms=None,
                       impairment=ImpairmentConfig(), netem_nonce=0, final=final,
                       rejections=Rejections(), stale_s=2.0, rate_hz=10.0,
                       conflicted=conflicted)


def test_an_observer_names_a_conflict_from_the_router_and_the_agents():
    from rdv.comms.messages import ROUTER_ID, Voices

    log = ConflictLog()
    log.status(_status(0, (3,)))
    assert log.update(1.0) == ({3}, frozenset())
    log.router(Voices(src=ROUTER_ID, seq=0, t=1.5, conflicted=(3,), sessions=(2,)))
    log.status(_status(3, (0, 1, 2)))           # the thief's status on agent 3's key
    assert log.now() == {3}
    assert log.update(2.0) == (frozenset(), frozenset())
    log.router(Voices(src=ROUTER_ID, seq=1, t=4.0, conflicted=(), sessions=()))
    log.status(_status(0, ()))
    log.status(_status(3, (), final=True))
    assert log.update(4.0) == (frozenset(), {3})
    assert log.to_json() == [{"id": 3, "first_t_s": 1.0, "last_t_s": 2.0, "now": False,
                              "router_sessions": 2, "ignored_by": [0],
                              "why": log.describe(3)}]
    assert log.describe(3) == ("the router saw 2 sessions with its certificate; ignored by "
                               "agents 0")
