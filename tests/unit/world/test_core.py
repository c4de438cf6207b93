"""The world's rules without I/O: bodies come and go, failsafe, lockstep bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from rdv.comms.config import ConfigError
from rdv.comms.impairment import ImpairmentUpdate
from rdv.comms.messages import TOOL_ID, Command, Netem
from rdv.kinds import InitialPose
from rdv.world.core import BodyInit, WorldCore, WorldParams
from rdv.world.node import NetemMemory

pytestmark = pytest.mark.unit


def params(**kw):
    bodies = (BodyInit(0, "single_integrator", InitialPose((0.0, 0.0))),
              BodyInit(1, "single_integrator", InitialPose((10.0, 0.0))),
              BodyInit(2, "single_integrator", InitialPose((0.0, 5.0)), join_at_s=1.0))
    return WorldParams(dim=2, bodies=bodies, **kw)


def cmd(i, t, u, next_t=None):
    return Command(src=i, seq=0, t=t, kind="single_integrator", u=u,
                   next_t=t + 0.1 if next_t is None else next_t)


def test_bodies_appear_at_their_scenario_pose_and_vanish():
    w = WorldCore(params())
    assert w.start_quorum == 2 and not w.started
    assert w.add_body(0) is None and w.add_body(1) is None and w.started
    assert "not in the scenario" in w.add_body(9)
    ids, P, _ = w.snapshot()
    assert ids == [0, 1]
    np.testing.assert_array_equal(P, [[0.0, 0.0], [10.0, 0.0]])
    assert w.remove_body(0) and not w.remove_body(0)
    assert w.snapshot()[0] == [1]


def test_step_applies_commands_then_the_failsafe():
    w = WorldCore(params(command_timeout_s=0.05))
    w.add_body(0)
    assert w.set_command(cmd(0, 0.0, (1.0, 2.0))) is None
    for _ in range(5):
        w.step()
    _, P, _D = w.snapshot()
    np.testing.assert_allclose(P[0], [0.05, 0.10])
    for _ in range(10):                    # the command is now older than 0.05 s: stop
        w.step()
    _, P2, D2 = w.snapshot()
    np.testing.assert_allclose(P2[0], [0.06, 0.12])
    assert D2[0] == pytest.approx(np.hypot(0.06, 0.12))
    assert w.odometry("single_integrator").velocities[0].tolist() == [0.0, 0.0]


def test_commands_that_do_not_fit_are_refused():
    w = WorldCore(params())
    w.add_body(0)
    assert w.set_command(cmd(5, 0.0, (0.0, 0.0)))[0] == "body"
    assert "kind" in w.set_command(Command(src=0, seq=0, t=0.0, kind="car", u=(1.0, 0.0),
                                           next_t=0.1))
    assert "values" in w.set_command(cmd(0, 0.0, (1.0, 2.0, 3.0)))[1]


def test_a_command_stamped_ahead_of_the_world_cannot_pin_its_body():
    w = WorldCore(params())
    w.add_body(0)
    w.set_command(cmd(0, 0.0, (1.0, 0.0)))
    assert w.set_command(cmd(0, 1e9, (50.0, 0.0)))[0] == "future"
    w.step()
    assert w.set_command(cmd(0, w.t, (0.0, 2.0))) is None      # the genuine next one counts
    assert w.groups["single_integrator"].commands[0].tolist() == [0.0, 2.0]


def test_lockstep_waits_for_the_due_agents_only():
    w = WorldCore(params())
    w.add_body(0)
    w.add_body(1)
    assert w.waiting_for() == [0, 1]                    # new bodies: their first command
    w.set_command(cmd(0, 0.0, (0.0, 0.0), next_t=0.1))
    assert w.waiting_for() == [1]
    w.mark_late([1])
    assert w.waiting_for() == []
    w.step()
    assert w.waiting_for() == []                        # 0 is due at tick 10, 1 is late
    for _ in range(9):
        w.step()
    assert w.tick == 10 and w.waiting_for() == [0]
    w.set_command(cmd(1, 0.1, (0.0, 0.0)))              # commanding again ends "late"
    w.set_command(cmd(0, 0.1, (0.0, 0.0)))
    assert w.waiting_for() == []


def test_odometry_is_published_at_its_rate_and_when_due_once_per_tick():
    w = WorldCore(params(odom_rate_hz=10.0))
    w.add_body(0)
    due = w.odometry_due()
    assert due == [("single_integrator", [0])]
    w.mark_odometry_sent("single_integrator", [0])
    assert w.odometry_due() == []                       # once per tick
    w.add_body(1)
    assert w.odometry_due() == [("single_integrator", [1])]
    w.mark_odometry_sent("single_integrator", [1])
    w.set_command(cmd(0, 0.0, (0.0, 0.0), next_t=0.05))
    w.set_command(cmd(1, 0.0, (0.0, 0.0), next_t=0.1))
    for _ in range(5):
        w.step()
    assert w.odometry_due() == [("single_integrator", [0])]   # 0 asked for t = 0.05


def test_an_agent_acting_at_the_odometry_rate_gets_one_odometry_per_period_at_its_phase():
    w = WorldCore(params(odom_rate_hz=10.0))          # dt 0.01 s: a period is 10 ticks
    w.add_body(0)                                     # acts at t = 0.03 + 0.1 k
    w.add_body(1)                                     # silent: never commands
    sent = {0: [], 1: []}
    for _ in range(40):
        for kind, rows in w.odometry_due():
            w.mark_odometry_sent(kind, rows)
            for r in rows:
                sent[r].append(w.tick)
                if r == 0:
                    nxt = 3 if w.tick < 3 else w.tick + 10
                    w.set_command(cmd(0, w.t, (0.0, 0.0), next_t=nxt * 0.01))
        w.step()
    assert sent[0] == [0, 3, 13, 23, 33]
    assert sent[1] == [0, 10, 20, 30]


def test_scheduled_joins_are_pending_until_they_appear():
    w = WorldCore(params())
    w.add_body(0)
    w.add_body(1)
    for _ in range(99):
        w.step()
    assert w.joins_pending() == []
    w.step()
    assert w.joins_pending() == [2]
    w.add_body(2)
    assert w.joins_pending() == []
    w.remove_body(2)
    assert w.joins_pending() == []                      # it was here once: no more waiting


def test_metrics_use_world_metrics():
    w = WorldCore(params(metrics_eps_m=1.0))
    w.add_body(0)
    w.add_body(1)
    mt = w.swarm_metrics()
    assert mt["diameter"] == pytest.approx(10.0) and mt["dxm"] == pytest.approx(10.0)


def test_invalid_world_params_name_the_field():
    with pytest.raises(ConfigError) as info:
        params(dt_s=0.0)
    assert info.value.field == "dt"
    with pytest.raises(ConfigError):
        WorldParams(dim=2, bodies=(BodyInit(0, "no_such_kind", InitialPose((0.0, 0.0))),))
    with pytest.raises(ConfigError):
        WorldParams(dim=3, bodies=(BodyInit(0, "single_integrator", InitialPose((0.0, 0.0))),))


def _netem(target=None, reset=False, **kw):
    return Netem(src=TOOL_ID, seq=0, t=0.0, nonce=1, target=target, reset=reset,
                 update=ImpairmentUpdate(**kw))


def test_netem_memory_replays_the_current_setting_to_a_new_agent():
    mem = NetemMemory()
    assert mem.replay_for(3) is None
    mem.record(_netem(loss=0.3))
    mem.record(_netem(target=3, delay_s=1.0))
    mem.record(_netem(jitter_s=0.1))
    assert mem.replay_for(3) == (True, ImpairmentUpdate(loss=0.3, delay_s=1.0, jitter_s=0.1))
    assert mem.replay_for(4) == (True, ImpairmentUpdate(loss=0.3, jitter_s=0.1))
    mem.record(_netem(target=3, reset=True, range_m=5.0))
    assert mem.replay_for(3) == (True, ImpairmentUpdate(range_m=5.0))
    mem.record(_netem(reset=True))
    assert mem.replay_for(3) == (True, ImpairmentUpdate())


def test_contacts_are_found_every_step_and_each_episode_is_reported_once():
    """Two bodies of 0.5 m, 2.05 m apart, driven at each other at 1 m/s each, then apart:
    one contact episode, handed out once, in the next metrics only."""
    bodies = (BodyInit(0, "single_integrator", InitialPose((0.0, 0.0)), radius_m=0.5),
              BodyInit(1, "single_integrator", InitialPose((2.05, 0.0)), radius_m=0.5))
    w = WorldCore(WorldParams(dim=2, bodies=bodies, dt_s=0.1, command_timeout_s=100.0))
    w.add_body(0)
    w.add_body(1)
    w.set_command(cmd(0, 0.0, (1.0, 0.0)))
    w.set_command(cmd(1, 0.0, (-1.0, 0.0)))
    w.step()                                    # d = 1.85: gap 0.85
    assert w.swarm_metrics()["gap"] == pytest.approx(0.85)
    events = []
    for _ in range(5):                          # d = 1.65, 1.45, 1.25, 1.05, 0.85
        w.step()
        events += w.take_contact_events()
    m = w.swarm_metrics()
    assert [(e.i, e.j) for e in events] == [(0, 1)]
    assert events[0].t == pytest.approx(0.6) and events[0].gap_m == pytest.approx(-0.15)
    assert m["contacts"] == 1 and m["new_contacts"] == (0, 1)
    assert m["gap"] == pytest.approx(-0.15) and m["min_gap"] == pytest.approx(-0.15)
    w.set_command(cmd(0, w.t, (-1.0, 0.0)))
    w.set_command(cmd(1, w.t, (1.0, 0.0)))
    for _ in range(3):
        w.step()
    assert w.take_contact_events() == []
    m = w.swarm_metrics()
    assert m["contacts"] == 1 and m["new_contacts"] == ()
    assert m["gap"] == pytest.approx(0.45) and m["min_gap"] == pytest.approx(-0.15)


def test_point_bodies_report_no_gaps():
    w = WorldCore(params())
    w.add_body(0)
    w.add_body(1)
    w.step()
    m = w.swarm_metrics()
    assert m["gap"] is None and m["min_gap"] is None and m["contacts"] == 0
