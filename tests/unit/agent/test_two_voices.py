"""An agent ignores a neighbour that speaks with two voices, until one voice remains; an
honest agent that restarts is one voice."""

from __future__ import annotations

import numpy as np
import pytest

from rdv.agent.core import AgentCore, is_back_step, sequence_gap
from rdv.comms.messages import ROUTER_ID, WORLD_ID, Beacon, Odometry, Voices
from rdv.comms.voices import VOICE_WINDOW_S
from rdv.scenario import AgentParams

pytestmark = pytest.mark.unit


def odom(t, pos=(0.0, 0.0)):
    return Odometry(src=WORLD_ID, seq=round(t * 100), t=t, body=0, kind="single_integrator",
                    position=pos, velocity=(0.0, 0.0), heading=None, aux=())


def beacon(src, seq, t, pos):
    return Beacon(src=src, seq=seq, t=t, kind="single_integrator", position=pos,
                  velocity=(0.0, 0.0), heading=None, wall_ns=0)


def voices(*conflicted, sessions=None):
    return Voices(src=ROUTER_ID, seq=0, t=0.0, conflicted=conflicted,
                  sessions=sessions or (2,) * len(conflicted))


def test_a_back_step_is_any_number_not_above_the_newest_but_a_confirmed_restart():
    def step(state, seq):
        return is_back_step(state, seq, sequence_gap(state, seq)[1])
    assert not step(None, 5) and not step((5, None), 6) and not step((5, None), 9)
    assert step((5, None), 5) and step((5, None), 4)          # a repeat, or back
    assert step((500, None), 0)                               # a restart's first message...
    assert not step((500, 0), 1)                              # ... and the one confirming it
    assert step((500, 0), 400)                                # not a restart after all


def run_thief(core, t_end, thief_lead_s=0.9):
    """Agent 3 beacons from (10, 0) at 10 Hz; a thief on its key stamps beacons thief_lead_s
    ahead, from (−40, 0), numbered one past the genuine ones (so it always wins the table
    by time stamp). The owner, agent 0 at the origin, acts every 0.1 s."""
    t, seq, outcomes = 0.0, 0, []
    while t <= t_end + 1e-9:
        outcomes.append(core.receive_beacon(beacon(3, seq, t, (10.0, 0.0))))
        core.receive_beacon(beacon(3, seq + 1, t + thief_lead_s, (-40.0, 0.0)))
        out = core.on_odometry(odom(t))
        seq += 1
        t = round(t + 0.1, 10)
    return out, outcomes


def test_a_thiefs_interleaved_beacons_make_the_agent_conflicted_and_ignored():
    core = AgentCore(AgentParams(agent_id=0, eps_m=1.0, L=1))
    out, outcomes = run_thief(core, 1.0)
    assert 3 in core.voices and core.voices.signals(3) == ("sequence",)
    assert outcomes.index("conflicted") <= 2                  # within two beacon periods
    assert 3 not in core.table                                # forgotten, not followed
    assert out.command.u == (0.0, 0.0) and out.links.neighbours == ()
    assert core.status().conflicted == (3,)
    assert any("agent 3 speaks with two voices" in n for n in core.notices)


def test_the_conflict_ends_when_one_voice_has_been_heard_for_a_window():
    core = AgentCore(AgentParams(agent_id=0, eps_m=1.0, L=1))
    run_thief(core, 1.0)
    t, seq = 1.1, 11
    for _ in range(int(VOICE_WINDOW_S / 0.1) + 5):         # the thief is gone
        core.receive_beacon(beacon(3, seq, t, (10.0, 0.0)))
        out = core.on_odometry(odom(t))
        seq, t = seq + 1, round(t + 0.1, 10)
    assert 3 not in core.voices and core.status().conflicted == ()
    assert out.links.neighbours == (3,)                       # followed again
    np.testing.assert_allclose(out.command.u, (10.0, 0.0))


def test_an_honest_agent_that_restarts_is_one_voice():
    core = AgentCore(AgentParams(agent_id=0))
    t = 0.0
    for seq in range(30):                                     # agent 3 runs ...
        core.receive_beacon(beacon(3, seq, t, (10.0, 0.0)))
        core.on_odometry(odom(t))
        t = round(t + 0.1, 10)
    for seq in range(30):                                     # ... and restarts, its token
        core.receive_beacon(beacon(3, seq, t, (10.0, 0.0)))   # never seen to go
        core.on_odometry(odom(t))
        t = round(t + 0.1, 10)
    core.peer_departed(3)                                     # then it leaves and comes back
    for seq in range(30):
        core.receive_beacon(beacon(3, seq, t, (10.0, 0.0)))
        out = core.on_odometry(odom(t))
        t = round(t + 0.1, 10)
    assert core.voices.conflicted == frozenset() and out.links.neighbours == (3,)


def test_the_routers_word_starts_and_ends_a_conflict():
    core = AgentCore(AgentParams(agent_id=0))
    core.on_odometry(odom(0.0))
    core.receive_beacon(beacon(3, 0, 0.05, (10.0, 0.0)))
    core.on_voices(voices(3, 7, sessions=(2, 3)))
    assert 3 not in core.table and core.voices.conflicted == {3, 7}
    assert core.receive_beacon(beacon(3, 1, 0.1, (10.0, 0.0))) == "conflicted"
    assert "the router sees 2 sessions" in core.notices[0]
    core.on_voices(voices(7))
    assert core.receive_beacon(beacon(3, 2, 0.2, (10.0, 0.0))) == "new"
    assert core.on_odometry(odom(0.2)).links.neighbours == (3,)
    assert core.status().conflicted == (7,)


def test_an_agent_told_its_own_certificate_is_used_twice_says_so():
    core = AgentCore(AgentParams(agent_id=3))
    core.on_voices(voices(3))
    assert core.status().conflicted == ()
    assert "another session presents this agent's certificate" in core.notices[0]
