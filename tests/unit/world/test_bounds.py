"""Physics bounds every body: each kind's ``govern`` (its actuator limits and the world's
speed bound), the world applying it to every command, and the bodies that leave the world
failing once, reported, never raised, while the others carry on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.comms import codec
from rdv.comms.config import ConfigError
from rdv.comms.messages import MAX_ABS_COMMAND, MAX_ABS_VELOCITY_MPS, WORLD_ID, Command, Metrics
from rdv.kinds import KINDS, InitialPose
from rdv.math.dynamics import limit_speed
from rdv.world.core import BODIES, BodyInit, WorldCore, WorldParams

pytestmark = pytest.mark.unit

HUGE = MAX_ABS_COMMAND              # the largest command component a message carries


def _params(kind: str) -> object:
    return KINDS[kind].body.params({})


def test_limit_speed_keeps_the_direction_and_leaves_slower_rows_bit_for_bit():
    v = np.array([[3.0, 4.0], [0.3, 0.4], [-1e6, 1e6]])
    out, over = limit_speed(v, 1.0)
    assert over.tolist() == [True, False, True]
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), [1.0, 0.5, 1.0])
    np.testing.assert_allclose(out[0], [0.6, 0.8])
    assert out[1].tobytes() == v[1].tobytes()
    same, none = limit_speed(v[1:2], 1.0)
    assert same is not None and not none.any() and same.tobytes() == v[1:2].tobytes()


def test_every_body_kind_has_a_governor():
    assert set(BODIES) == {"single_integrator", "double_integrator", "car",
                           "pointmass_aircraft"}
    assert all(k.body.govern is not None for k in BODIES.values())


@pytest.mark.parametrize("kind", sorted(BODIES))
def test_commands_within_every_limit_pass_bit_for_bit(kind):
    """An honest command (below the bound) reaches the body unchanged, for every kind."""
    k = BODIES[kind]
    m = 3 if kind == "pointmass_aircraft" else 2
    p = _params(kind)
    states = np.stack([k.body.init(InitialPose(tuple([1.0] * m)), m, p)] * 2)
    u = k.control(np.array([[0.5] * m, [-0.2] * m]), k.body.odometry(states, p),
                  k.control_params({}), None, 0.01)[0]
    out, over = k.body.govern(states, u, 0.01, p, 1e4)
    assert not over.any()
    assert np.asarray(out, dtype=np.float64).tobytes() == np.asarray(u).tobytes()


@pytest.mark.parametrize("kind", sorted(BODIES))
def test_a_hostile_command_moves_no_body_faster_than_the_bound(kind):
    """Commands of the codec's largest values on every component: after many steps every
    kind's body moves at most at the speed bound (the aircraft within g·dt of it)."""
    k = BODIES[kind]
    m = 3 if kind == "pointmass_aircraft" else 2
    p = _params(kind)
    v_max, dt = 25.0, 0.01                  # above the aircraft's start airspeed (20 m/s)
    states = k.body.init(InitialPose(tuple([0.0] * m)), m, p)[None, :]
    u = np.full((1, k.command_size(m)), HUGE)
    fastest = 0.0
    cut_once = False
    for _ in range(300):
        g, over = k.body.govern(states, u, dt, p, v_max)
        cut_once |= bool(over[0])
        before = k.body.odometry(states, p).positions
        states = k.body.step(states, g, dt, p)
        moved = np.linalg.norm(k.body.odometry(states, p).positions - before) / dt
        fastest = max(fastest, moved)
    assert cut_once
    slack = p.model.g_mps2 * dt if kind == "pointmass_aircraft" else 1e-9
    assert fastest <= v_max + slack + 1e-9, fastest
    assert fastest > 0.5 * v_max            # and it does move: the bound, not a stop


def test_a_cars_steering_stop_and_wheel_limit_hold_for_hostile_commands():
    k = BODIES["car"]
    p = k.body.params({"max_wheel_speed_radps": 20.0})
    states = k.body.init(InitialPose((0.0, 0.0)), 2, p)[None, :]
    out, over = k.body.govern(states, np.array([[HUGE, -HUGE]]), 0.01, p, 1e4)
    assert not over[0]                      # the wheel limit, not the bound, held it
    assert out[0].tolist() == [20.0, -p.max_steer_rad]


def test_the_double_integrators_saturation_comes_first():
    k = BODIES["double_integrator"]
    p = k.body.params({"saturation_mps2": 1.0})
    states = np.array([[0.0, 0.0, 0.0, 0.0]])
    out, over = k.body.govern(states, np.array([[HUGE, -HUGE]]), 0.01, p, 1e4)
    assert out[0].tolist() == [1.0, -1.0] and not over[0]


# --------------------------------------------------------------------------- the world


def world(**kw):
    bodies = tuple(BodyInit(i, "single_integrator", InitialPose((float(i), 0.0)))
                   for i in range(3))
    return WorldCore(WorldParams(dim=2, bodies=bodies, **kw))


def command(i, t, u):
    return Command(src=i, seq=0, t=t, kind="single_integrator", u=u, next_t=t + 0.1)


def run(w, steps, hostile=1, u=(HUGE, HUGE)):
    for _ in range(steps):
        w.set_command(command(hostile, w.t, u))
        w.set_command(command(0, w.t, (0.1, 0.0)))
        w.step()


def test_the_world_holds_a_hostile_command_to_the_speed_bound_and_says_so_once():
    w = world(max_body_speed_mps=5.0)
    for i in range(3):
        w.add_body(i)
    run(w, 100)                             # 1 s
    _, P, D = w.snapshot()
    assert D[1] == pytest.approx(5.0, rel=1e-9)               # 5 m/s for 1 s, straight
    np.testing.assert_allclose(P[1], [1.0 + 5.0 / math.sqrt(2), 5.0 / math.sqrt(2)])
    assert D[0] == pytest.approx(0.1)                         # the honest one: untouched
    assert w.take_bounded() == [1] and w.take_bounded() == []
    assert w.swarm_metrics()["bounded"] == (1,)


def test_a_body_that_leaves_the_world_fails_once_and_the_others_carry_on():
    w = world(max_body_speed_mps=100.0, extent_m=50.0)
    for i in range(3):
        w.add_body(i)
    run(w, 200)                             # body 1 passes x = 50 m after ~0.7 s
    failures = w.take_failures()
    assert [f.agent_id for f in failures] == [1] and w.take_failures() == []
    assert "left the world" in failures[0].reason and "extent 50 m" in failures[0].reason
    assert 0.6 < failures[0].t < 0.8
    ids, P, _ = w.snapshot()
    assert ids == [0, 2] and P[0, 0] == pytest.approx(0.2)
    mt = w.swarm_metrics()
    assert mt["failed"] == (1,) and mt["ids"] == [0, 2]
    # Its commands are refused by name, and no token brings the body back.
    assert w.set_command(command(1, w.t, (1.0, 0.0)))[0] == "failed"
    assert "failed at t =" in w.add_body(1) and 1 not in w.kind_of


def test_metrics_always_encode_whatever_one_body_is_commanded():
    """The crash of issue 18: u = (1e6, 1e6) with no bound at all took a body past the
    codec's position limit, and the metrics raised. At the widest settings the world
    allows (the defaults), the body fails at the extent instead and every metrics
    message encodes."""
    w = world(dt_s=0.5)
    assert w.p.max_body_speed_mps == MAX_ABS_VELOCITY_MPS and w.p.extent_m == 1e6
    for i in range(3):
        w.add_body(i)
    for _ in range(300):                    # 1e4 m/s on the diagonal: past 1e6 m at ~141 s
        run(w, 1)
        mt = w.swarm_metrics()
        codec.encode(Metrics(
            src=WORLD_ID, seq=0, t=w.t, alive=len(mt["ids"]), ids=tuple(mt["ids"]),
            positions=tuple(map(tuple, mt["positions"].tolist())),
            travelled=tuple(mt["travelled"].tolist()), diameter=float(mt["diameter"]),
            dxm=float(mt["dxm"]), eps=1.0, rejected=codec.m.Rejections(),
            failed=mt["failed"], bounded=mt["bounded"]))
    assert w.failed.keys() == {1}


def test_the_settings_are_checked():
    with pytest.raises(ConfigError, match="max_body_speed"):
        world(max_body_speed_mps=2e4)
    with pytest.raises(ConfigError, match="extent"):
        world(extent_m=0.0)
