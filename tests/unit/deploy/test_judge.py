"""The convergence judge of rdv up (deploy.judge), by hand: diameter held for `hold` with
every expected agent present, the aircraft's orbit criterion, every agent gone, a stalled
sim clock, the timeout."""

from __future__ import annotations

import math

import pytest

from rdv.comms.messages import WORLD_ID, Beacon, Metrics, Rejections
from rdv.deploy.judge import CONVERGED, TIMEOUT, Judge, JudgeParams, View

pytestmark = pytest.mark.unit

P = JudgeParams(delta_m=0.1, hold_s=1.0, timeout_s=100.0, stall_wall_s=60.0)


def metrics(t: float, diameter: float, ids=(0, 1, 2)) -> Metrics:
    return Metrics(src=WORLD_ID, seq=0, t=t, alive=len(ids), ids=tuple(ids),
                   positions=tuple((0.0, 0.0) for _ in ids), travelled=tuple(0.0 for _ in ids),
                   diameter=diameter, dxm=diameter, eps=1.0, rejected=Rejections())


def view(t: float, diameter: float | None = None, ids=(0, 1, 2), wall: float | None = None,
         expected=(0, 1, 2), alive=(0, 1, 2), pending=False, **kw) -> View:
    return View(t_s=t, wall_s=t if wall is None else wall,
                metrics=None if diameter is None else metrics(t, diameter, ids),
                expected=frozenset(expected), pending=pending, alive=frozenset(alive),
                ever_alive=frozenset(kw.pop("ever_alive", alive)), **kw)


def test_converged_when_the_diameter_holds_below_delta_for_hold():
    j = Judge(P)
    assert j.step(view(1.0, 5.0)) is None
    assert j.step(view(2.0, 0.09)) is None and j.below_since == 2.0
    assert j.step(view(2.5, 0.2)) is None and j.below_since is None     # back up: restart
    assert j.step(view(3.0, 0.05)) is None
    assert j.step(view(3.9, 0.05)) is None
    assert j.step(view(4.0, 0.05)) == CONVERGED and j.below_since == 3.0


def test_not_converged_while_an_expected_agent_is_missing_or_to_join():
    j = Judge(P)
    for t in (1.0, 2.0, 3.0):       # agent 2 runs but has no body in the metrics yet
        assert j.step(view(t, 0.01, ids=(0, 1))) is None
    for t in (4.0, 5.0, 6.0):       # a late joiner is still due
        assert j.step(view(t, 0.01, pending=True)) is None
    assert j.step(view(7.0, 0.01)) is None
    assert j.step(view(8.0, 0.01)) == CONVERGED


def test_every_agent_gone_ends_the_run():
    j = Judge(P)
    assert j.step(view(0.0, alive=(), ever_alive=())) is None     # none has come up yet
    assert j.step(view(1.0, 5.0, alive=(0, 2))) is None           # some are still there
    reason = j.step(view(1.1, 5.0, alive=(), ever_alive=(0, 1, 2)))
    assert reason is not None and reason.startswith("every agent is gone")
    late = Judge(P)                                                # a join is still due
    assert late.step(view(1.0, 5.0, alive=(), ever_alive=(0,), pending=True)) is None


def test_a_stalled_clock_and_the_timeout():
    j = Judge(P)
    assert j.step(view(5.0, 5.0, wall=0.0)) is None
    assert j.step(view(5.0, 5.0, wall=59.0)) is None
    assert "stalled" in j.step(view(5.0, 5.0, wall=61.0))
    t = Judge(P)
    assert t.step(view(99.9, 5.0)) is None
    assert t.step(view(100.0, 5.0)) == TIMEOUT


def test_before_the_start_it_waits_while_agents_keep_joining():
    """At t = 0 (the world holding its clock for its quorum) the wait restarts at every
    join: agents that come up slowly, one after another, are not a stalled clock."""
    p = JudgeParams(delta_m=0.1, hold_s=1.0, timeout_s=100.0, stall_wall_s=10.0,
                    start_wall_s=30.0)
    j = Judge(p)
    assert j.step(view(0.0, wall=0.0, alive=(), ever_alive=())) is None
    assert j.step(view(0.0, wall=29.0, alive=(), ever_alive=())) is None   # past stall_wall_s
    assert j.step(view(0.0, wall=29.5, alive=(0,), ever_alive=(0,))) is None
    assert j.step(view(0.0, wall=59.0, alive=(0,), ever_alive=(0,))) is None  # 29.5 s after
    assert j.step(view(0.0, wall=59.4, alive=(0, 1), ever_alive=(0, 1))) is None
    reason = j.step(view(0.0, wall=89.5, alive=(0, 1), ever_alive=(0, 1)))
    assert reason == "the sim clock did not start: 2 agent(s) joined, and no other for 30 s (wall)"
    # Once it runs, the stall limit applies from the clock's last move.
    r = Judge(p)
    assert r.step(view(0.0, wall=0.0)) is None
    assert r.step(view(0.5, wall=25.0)) is None
    assert r.step(view(0.5, wall=34.0)) is None
    assert "stalled for 10 s" in r.step(view(0.5, wall=35.5))


def aircraft(centre: tuple[float, float], r: float, n: int, t: float) -> dict[int, Beacon]:
    """n aircraft on a circle of radius r about centre, flying counter-clockwise (so their
    orbit centres, at r to their left, are the centre itself)."""
    out = {}
    for k in range(n):
        a = 2 * math.pi * k / n
        pos = (centre[0] + r * math.cos(a), centre[1] + r * math.sin(a), 600.0 + 10 * k)
        vel = (-25.0 * math.sin(a), 25.0 * math.cos(a), 0.0)
        out[k + 1] = Beacon(src=k + 1, seq=0, t=t, kind="fixed_wing", position=pos,
                            velocity=vel, heading=None, wall_ns=0)
    return out


def test_aircraft_converge_when_all_orbit_one_centre_for_hold_in_their_own_time():
    p = JudgeParams(delta_m=50.0, hold_s=2.0, timeout_s=500.0,
                    vehicle_ids=frozenset({1, 2, 3, 4}), loiter_radius_m=150.0)
    ids = (1, 2, 3, 4)
    j = Judge(p)
    apart = aircraft((0.0, 0.0), 900.0, 4, 10.0)
    assert j.step(view(10.0, expected=ids, alive=ids, aircraft=apart)) is None
    assert j.orbit is not None and not j.orbit.converged
    for t in (20.0, 21.0):
        assert j.step(view(t, expected=ids, alive=ids,
                           aircraft=aircraft((300.0, 0.0), 150.0, 4, t))) is None
    # the world's clock is ahead of the aircraft's: the hold counts in theirs
    assert j.step(view(40.0, expected=ids, alive=ids,
                       aircraft=aircraft((300.0, 0.0), 150.0, 4, 21.5))) is None
    assert j.step(view(41.0, expected=ids, alive=ids,
                       aircraft=aircraft((300.0, 0.0), 150.0, 4, 22.0))) == CONVERGED
    lo, hi = j.orbit_radii_range
    assert lo == pytest.approx(150.0) and hi == pytest.approx(150.0)
    # one aircraft down: not converged, whatever the others do
    k = Judge(p)
    for t in (20.0, 30.0):
        assert k.step(view(t, expected=(1, 2, 3), alive=(1, 2, 3), ever_alive=ids,
                           aircraft=aircraft((300.0, 0.0), 150.0, 4, t))) is None


def test_rdv_status_refuses_a_status_stamped_far_ahead_of_the_world_clock():
    """The holder of agent 3's certificate could otherwise make agent 3's row show
    t = 1e9 for good (the newest arrival is displayed)."""
    from rdv.comms import keys
    from rdv.comms.impairment import ImpairmentConfig
    from rdv.comms.messages import AgentStatus, Clock, Rejections
    from rdv.comms.receive import Rejections as Refusals
    from rdv.deploy.status import _View

    refusals = Refusals()
    view = _View(refusals)

    def status(t):
        return AgentStatus(src=3, seq=0, t=t, kind="single_integrator", sent=1, received=0,
                           dropped_loss=0, dropped_range=0, rejected=0, outdated=0,
                           expired=0, missed_beacons=0, missed_odometry=0, table=(),
                           neighbours=(), latency_p50_ms=None, latency_p99_ms=None,
                           impairment=ImpairmentConfig(), netem_nonce=0, final=False,
                           rejections=Rejections(), stale_s=2.0, rate_hz=10.0)

    view.on_clock(keys.clock("s"), Clock(src=-1, seq=0, t=5.0, tick=500, dt=0.01, speed=1.0,
                                         rate=1.0, wall_ns=0))
    view.on_status(keys.status("s", 3), status(5.1))
    view.on_status(keys.status("s", 3), status(1e9))
    assert view.statuses[3].t == 5.1
    assert refusals.counts().by_reason == (("future", 1),)


def test_rdv_status_checks_a_status_held_from_before_the_world_clock_once_it_comes():
    """A status stamped 1e9 that came before the first clock (nothing to check it against
    then) is dropped when the clock comes: the real agent's next status is shown."""
    from rdv.comms import keys
    from rdv.comms.impairment import ImpairmentConfig
    from rdv.comms.messages import AgentStatus, Clock, Rejections
    from rdv.comms.receive import Rejections as Refusals
    from rdv.deploy.status import _View

    refusals = Refusals()
    view = _View(refusals)
    forged = AgentStatus(src=3, seq=0, t=1e9, kind="single_integrator", sent=1, received=0,
                         dropped_loss=0, dropped_range=0, rejected=0, outdated=0, expired=0,
                         missed_beacons=0, missed_odometry=0, table=(), neighbours=(),
                         latency_p50_ms=None, latency_p99_ms=None,
                         impairment=ImpairmentConfig(), netem_nonce=0, final=False,
                         rejections=Rejections(), stale_s=2.0, rate_hz=10.0)
    view.on_status(keys.status("s", 3), forged)
    assert 3 in view.statuses
    view.on_clock(keys.clock("s"), Clock(src=-1, seq=0, t=5.0, tick=500, dt=0.01, speed=1.0,
                                         rate=1.0, wall_ns=0))
    assert 3 not in view.statuses
    assert refusals.counts().by_reason == (("future", 1),)


def placed(t: float, positions: dict[int, tuple[float, float]], failed=()) -> Metrics:
    """Metrics of bodies at ``positions``, the world's diameter of them all."""
    import numpy as np

    from rdv.math.metrics import diameter

    ids = tuple(sorted(positions))
    P = np.array([positions[i] for i in ids])
    return Metrics(src=WORLD_ID, seq=0, t=t, alive=len(ids), ids=ids,
                   positions=tuple(map(tuple, P.tolist())), travelled=(0.0,) * len(ids),
                   diameter=float(diameter(P)), dxm=0.0, eps=1.0, rejected=Rejections(),
                   failed=tuple(failed))


def test_a_failed_body_is_not_waited_for_and_the_others_converge():
    """Body 2 left the world (the world removed it and lists it as failed) while agent 2's
    process still runs: the others' bodies are judged."""
    j = Judge(P)
    met = {0: (0.0, 0.0), 1: (0.05, 0.0)}
    for t in (1.0, 1.5):
        assert j.step(View(t_s=t, wall_s=t, metrics=placed(t, met, failed=(2,)),
                           expected=frozenset({0, 1, 2}), alive=frozenset({0, 1, 2}),
                           ever_alive=frozenset({0, 1, 2}))) is None
    assert j.step(View(t_s=2.0, wall_s=2.0, metrics=placed(2.0, met, failed=(2,)),
                       expected=frozenset({0, 1, 2}), alive=frozenset({0, 1, 2}),
                       ever_alive=frozenset({0, 1, 2}))) == CONVERGED
    assert j.judged == (0, 1)


def test_a_body_driven_by_someone_else_is_not_judged_as_the_swarms():
    """Agent 2's process is gone (not expected) but its body is still in the world, far
    out: someone else holds agent 2's token and commands its body. The expected agents'
    bodies are judged; the world's own diameter (every body) would never be ≤ δ."""
    j = Judge(P)
    bodies = {0: (0.0, 0.0), 1: (0.05, 0.0), 2: (900.0, 900.0)}
    for t in (1.0, 2.0):
        verdict = j.step(View(t_s=t, wall_s=t, metrics=placed(t, bodies),
                              expected=frozenset({0, 1}), alive=frozenset({0, 1, 2}),
                              ever_alive=frozenset({0, 1, 2})))
    assert verdict == CONVERGED and j.judged == (0, 1)
    assert placed(2.0, bodies).diameter > 1000.0


def test_the_progress_line_never_counts_more_agents_than_the_scenario():
    """The thief of issue 18 held agent 3's token after its process was killed: the line
    read "alive 10/9" (bodies over running processes). Now: bodies over the scenario's
    ground agents, and the body without its process named."""
    from rdv.deploy.summary import RunState
    from rdv.deploy.up import _progress_line

    st = RunState(metrics=placed(3.0, {i: (float(i), 0.0) for i in range(10)}, failed=()))
    line = _progress_line(st, Judge(P), 10, frozenset(set(range(10)) - {3}))
    assert "alive 10/10 (no process: 3)" in line
    st.metrics = placed(4.0, {i: (float(i), 0.0) for i in range(10) if i != 3}, failed=(3,))
    assert "alive 9/10 (failed 3)" in _progress_line(st, Judge(P), 10, frozenset(range(10)))
