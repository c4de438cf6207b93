"""The kinds registry (rdv/kinds/), driven in-process as the agent and world processes
drive it: each agent builds an OdomView from its body's odometry, computes its guidance
from the positions it hears and its command with its kind's controller; the world steps
each kind with its kind's body."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.comms.config import ConfigError
from rdv.kinds import KINDS, InitialPose, OdomRows, OdomView
from rdv.kinds.pointmass_aircraft import aircraft_lambda
from rdv.math.guidance import guidance_and_neighbours
from rdv.scenario import load_scenario
from rdv.sim.core import SimConfig, run

pytestmark = pytest.mark.unit

ALL_BODIES = {name: kind.body for name, kind in KINDS.items() if kind.body is not None}


class _Agent:
    def __init__(self, kind: str, control: dict | None = None) -> None:
        self.kind = kind
        self.spec = KINDS[kind]
        self.params = self.spec.control_params(control or {})
        self.state = None


def _lockstep(kinds, starts, control, body_params, *, dim, dt_s, control_every, steps,
              eps=0.5, L=1, headings=None):
    """A world with bodies of mixed kinds and one agent per body, in lockstep."""
    agents = [_Agent(k, control.get(k)) for k in kinds]
    params = {k: ALL_BODIES[k].params(body_params.get(k, {})) for k in set(kinds)}
    states = [ALL_BODIES[k].init(InitialPose(tuple(p), None if headings is None
                                             else headings[i]), dim, params[k])
              for i, (k, p) in enumerate(zip(kinds, starts, strict=True))]
    cmds = [ALL_BODIES[k].failsafe(s[None, :], params[k])[0] for k, s in zip(kinds, states,
                                                                             strict=True)]
    history = []
    for tick in range(steps):
        odo = [ALL_BODIES[k].odometry(s[None, :], params[k]) for k, s in zip(kinds, states,
                                                                               strict=True)]
        pos = np.stack([o.positions[0] for o in odo])
        history.append(pos.copy())
        if tick % control_every == 0:
            for i, a in enumerate(agents):
                uc, _ = guidance_and_neighbours(pos[i], np.delete(pos, i, axis=0), eps, L)
                view = OdomView(t=tick * dt_s, position=pos[i], velocity=odo[i].velocities[0],
                                heading=None if odo[i].headings is None
                                else float(odo[i].headings[0]), aux=odo[i].aux[0])
                cmds[i], a.state = a.spec.command(uc, view, a.params, a.state)
        states = [ALL_BODIES[k].step(s[None, :], c[None, :], dt_s, params[k])[0]
                  for k, s, c in zip(kinds, states, cmds, strict=True)]
    return np.stack(history), states


def test_double_integrator_entries_equal_the_simulator_bit_for_bit():
    X0 = np.array([[0.0, 0.0], [4.0, 1.0], [2.0, 5.0], [-1.0, 3.0]])
    hist, _ = _lockstep(["double_integrator"] * 4, X0,
                        {"double_integrator": {"b": 2.0, "Kd": 20.0}}, {}, dim=2, dt_s=0.01,
                        control_every=1, steps=300)
    r = run(SimConfig(dynamics="double_integrator", b=2.0, Kd=20.0, eps_m=0.5, L=1, dt_s=0.01,
                      max_steps=299, record_every=1, delta_m=1e-12, stall_window_s=0.0), X0)
    assert np.array_equal(hist, r.trajectory_m)


def test_mixed_kinds_converge_in_lockstep():
    """Four double integrators, three cars and three single integrators, agents at
    20 Hz, world at 100 Hz: the mixed run of rdv up mixed, without processes."""
    rng = np.random.default_rng(8)
    kinds = ["double_integrator"] * 4 + ["car"] * 3 + ["single_integrator"] * 3
    starts = rng.uniform(0.0, 6.0, size=(10, 2))
    hist, _ = _lockstep(kinds, starts,
                        {"double_integrator": {"b": 2.0, "Kd": 5.0},
                         "car": {"K1": 0.5, "K2": 10.0, "max_steer_rad": 1.5}},
                        {"car": {"max_steer_rad": 1.5}}, dim=2, dt_s=0.02, control_every=3,
                        steps=750, headings=list(rng.uniform(-math.pi, math.pi, 10)))
    diam = [np.linalg.norm(h[:, None] - h[None], axis=-1).max() for h in hist[::75]]
    assert diam[-1] < 0.05 * diam[0]


def test_cars_in_a_3d_world_stay_on_their_plane():
    kinds = ["car", "car", "pointmass_aircraft"]
    starts = np.array([[0.0, 0.0, 0.0], [30.0, 10.0, 0.0], [0.0, 200.0, 100.0]])
    hist, states = _lockstep(kinds, starts, {}, {}, dim=3, dt_s=0.02, control_every=5,
                             steps=500)
    assert (hist[:, :2, 2] == 0.0).all()
    v = states[2][3]
    assert 10.0 < v < 40.0


def test_aircraft_entry_integrates_its_own_state():
    spec = KINDS["pointmass_aircraft"]
    params = spec.control_params({})
    view = OdomView(t=0.0, position=np.zeros(3), velocity=np.array([20.0, 0.0, 0.0]),
                    heading=0.0, aux=np.array([20.0, 0.0, 0.0]))
    u0, st = spec.command(np.array([0.0, 30.0, 0.0]), view, params, None)
    assert u0[1] == pytest.approx(params.model.mass_kg * params.model.g_mps2)   # trim
    view1 = OdomView(t=0.1, position=np.zeros(3), velocity=view.velocity, heading=0.0,
                     aux=view.aux)
    u1, st1 = spec.command(np.array([0.0, 30.0, 0.0]), view1, params, st)
    assert st1[0] == 0.1 and u1[2] > 0.0            # banks toward +y (left turn, ψ ↑)


def test_lambda_from_velocity_when_no_aux():
    lam = np.array([25.0, 0.1, -2.0])
    vel = np.array([25 * math.cos(0.1) * math.cos(-2.0), 25 * math.cos(0.1) * math.sin(-2.0),
                    25 * math.sin(0.1)])
    view = OdomView(t=0.0, position=np.zeros(3), velocity=vel, heading=None, aux=np.zeros(0))
    np.testing.assert_allclose(aircraft_lambda(OdomRows.of(view))[0], lam, atol=1e-12)


def test_entry_params_validate():
    with pytest.raises(ConfigError, match=r"control\.Kd"):
        KINDS["double_integrator"].control_params({"Kd": -1.0})
    with pytest.raises(ConfigError, match=r"control\.bogus"):
        KINDS["car"].control_params({"bogus": 1})
    with pytest.raises(ConfigError, match="K_u"):
        KINDS["pointmass_aircraft"].control_params({"K_u": [1.0, 2.0]})
    with pytest.raises(ConfigError):
        ALL_BODIES["car"].params({"max_steer_rad": 2.0})
    with pytest.raises(ConfigError, match="dim"):
        ALL_BODIES["pointmass_aircraft"].init(InitialPose((0.0, 0.0)), 2, ALL_BODIES[
            "pointmass_aircraft"].params({}))
    body = ALL_BODIES["double_integrator"].params({"saturation_mps2": 1.0,
                                                   "drift_mps2": [0.0, 1.0]})
    s = np.array([[0.0, 0.0, 1.0, 0.0]])
    out = ALL_BODIES["double_integrator"].step(s, np.array([[5.0, 0.0]]), 1.0, body)
    np.testing.assert_allclose(out, [[1.5, 0.5, 2.0, 1.0]])
    np.testing.assert_allclose(ALL_BODIES["double_integrator"].failsafe(s, body), [[-1.0, 0.0]])


def test_mixed_scenario_loads_every_kind_from_the_one_registry():
    """rdv/scenario/scenarios/mixed.toml: its kinds are the registry's, nothing to merge."""
    s = load_scenario("mixed")
    kinds = sorted(a.params.kind for a in s.agents)
    assert kinds.count("double_integrator") == 4, kinds
    assert kinds.count("car") == 3 and kinds.count("single_integrator") == 3, kinds
    assert all(k in KINDS for k in kinds)


def test_the_fixed_wing_kind_offers_what_the_bridge_flies():
    """The scenario checks a fixed-wing agent's vehicle against rdv.kinds.fixed_wing
    (without importing the bridge, or JSBSim); the bridge's own tables must agree."""
    from rdv.kinds.fixed_wing import SIMULATED_AIRCRAFT, VEHICLE_BACKENDS
    from rdv.uav_bridge.bridge import BACKENDS
    from rdv.uav_bridge.cli import POINTMASS_AIRCRAFT
    from rdv.uav_bridge.jsbsim_backend import AIRFRAMES

    assert set(VEHICLE_BACKENDS) == set(BACKENDS)
    assert set(SIMULATED_AIRCRAFT) == set(AIRFRAMES) == set(POINTMASS_AIRCRAFT)


def test_the_car_keeps_the_barrier_along_its_heading_and_the_gathering_law_backs_off():
    """A car heading +x towards Uc = (3, 0), with a car it hears 0.8 m ahead (D = 0.7 m,
    γ = 2 /s): the barrier allows 0.1 m/s forward. The printed law is held to that; the
    gathering law, blocked, backs off at K1·|Uc| instead."""
    from rdv.math.separation import Separation, clearance

    view = OdomView(t=0.0, position=np.zeros(2), velocity=np.zeros(2), heading=0.0,
                    aux=np.zeros(0))
    keep = clearance(np.zeros(2), np.array([[0.8, 0.0]]), Separation(0.7, 2.0))
    car = KINDS["car"]
    printed = car.control_params({"max_steer_rad": 0.6})
    u, _ = car.command(np.array([3.0, 0.0]), view, printed, None, keep)
    assert u[0] * 0.05 == pytest.approx(0.1)                     # v = r·ω_h
    u, _ = car.command(np.array([3.0, 0.0]), view, printed, None)
    assert u[0] * 0.05 == pytest.approx(1.5)                     # no barrier: K1·|Uc|
    gather = car.control_params({"law": "gather", "max_steer_rad": 0.6})
    u, state = car.command(np.array([3.0, 0.0]), view, gather, None, keep)
    assert u[0] * 0.05 == pytest.approx(-1.5) and bool(state[1].blocked[0])


def test_the_car_laws_and_their_keys():
    car = KINDS["car"]
    assert car.control_params({}).law == "paper"
    g = car.control_params({"law": "gather", "stop_m": 0.2, "lookahead_s": 2.0})
    assert g.law == "gather" and g.gather.stop_m == 0.2 and g.gather.lookahead_s == 2.0
    with pytest.raises(ConfigError, match=r"control\.law"):
        car.control_params({"law": "drift"})
    with pytest.raises(ConfigError, match=r"control\.stop_m"):
        car.control_params({"stop_m": 0.2})                     # the printed law has none
