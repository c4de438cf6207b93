"""Registry entries for the dynamical kinds (rdv/agent/control_kinds.py, rdv/world/body_kinds.py),
driven in-process as the agent and world processes drive them: each agent builds an
OdomView from its body's odometry, computes its guidance from the positions it hears and
its command with its ControllerSpec; the world steps each kind with its BodySpec."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.agent.control_kinds import controller_specs, lambda_from_odometry
from rdv.agent.controllers import CONTROLLERS, OdomView
from rdv.comms.config import ConfigError
from rdv.math.guidance import guidance_and_neighbours
from rdv.sim.core import SimConfig, run
from rdv.world.bodies import BODIES, InitialPose
from rdv.world.body_kinds import body_specs

pytestmark = pytest.mark.unit

CONTROLLER_SPECS = controller_specs()
BODY_SPECS = body_specs()
ALL_CONTROLLERS = {**CONTROLLERS, **CONTROLLER_SPECS}
ALL_BODIES = {**BODIES, **BODY_SPECS}


class _Agent:
    def __init__(self, kind: str, control: dict | None = None) -> None:
        self.kind = kind
        self.spec = ALL_CONTROLLERS[kind]
        self.params = self.spec.make_params(control or {})
        self.state = None


def _lockstep(kinds, starts, control, body_params, *, dim, dt_s, control_every, steps,
              eps=0.5, L=1, headings=None):
    """A world with bodies of mixed kinds and one agent per body, in lockstep."""
    agents = [_Agent(k, control.get(k)) for k in kinds]
    params = {k: ALL_BODIES[k].make_params(body_params.get(k, {})) for k in set(kinds)}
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
    r = run(SimConfig(dynamics="double", b=2.0, Kd=20.0, eps_m=0.5, L=1, dt_s=0.01,
                      max_steps=299, record_every=1, delta_m=1e-12, stall_window_s=0.0), X0)
    assert np.array_equal(hist, r.trajectory_m)


def test_mixed_kinds_converge_in_lockstep():
    """Four double integrators, three cars and three single integrators, agents at
    20 Hz, world at 100 Hz: the issue's mixed run, without processes."""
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
    spec = CONTROLLER_SPECS["pointmass_aircraft"]
    params = spec.make_params({})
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
    np.testing.assert_allclose(lambda_from_odometry(view), lam, atol=1e-12)


def test_entry_params_validate():
    with pytest.raises(ConfigError, match=r"control\.Kd"):
        CONTROLLER_SPECS["double_integrator"].make_params({"Kd": -1.0})
    with pytest.raises(ConfigError, match=r"control\.bogus"):
        CONTROLLER_SPECS["car"].make_params({"bogus": 1})
    with pytest.raises(ConfigError, match="K_u"):
        CONTROLLER_SPECS["pointmass_aircraft"].make_params({"K_u": [1.0, 2.0]})
    with pytest.raises(ConfigError):
        BODY_SPECS["car"].make_params({"max_steer_rad": 2.0})
    with pytest.raises(ConfigError, match="dim"):
        BODY_SPECS["pointmass_aircraft"].init(InitialPose((0.0, 0.0)), 2, BODY_SPECS[
            "pointmass_aircraft"].make_params({}))
    body = BODY_SPECS["double_integrator"].make_params({"saturation_mps2": 1.0,
                                                        "drift_mps2": [0.0, 1.0]})
    s = np.array([[0.0, 0.0, 1.0, 0.0]])
    out = BODY_SPECS["double_integrator"].step(s, np.array([[5.0, 0.0]]), 1.0, body)
    np.testing.assert_allclose(out, [[1.5, 0.5, 2.0, 1.0]])
    np.testing.assert_allclose(BODY_SPECS["double_integrator"].failsafe(s, body), [[-1.0, 0.0]])


def test_mixed_scenario_loads_with_the_kinds_registered():
    """deploy/scenarios/mixed.toml, with the registries merged (in a child process, so
    this test does not change the registries other tests see)."""
    import subprocess
    import sys
    code = (
        "from rdv.agent.controllers import CONTROLLERS\n"
        "from rdv.agent.control_kinds import controller_specs\n"
        "CONTROLLERS.update(controller_specs())\n"
        "from rdv.world.bodies import BODIES\n"
        "from rdv.world.body_kinds import body_specs\n"
        "BODIES.update(body_specs())\n"
        "from pathlib import Path\n"
        "from rdv.scenario import load_scenario\n"
        "s = load_scenario(Path('src/rdv/scenario/scenarios/mixed.toml'))\n"
        "kinds = sorted(a.params.kind for a in s.agents)\n"
        "assert kinds.count('double_integrator') == 4, kinds\n"
        "assert kinds.count('car') == 3 and kinds.count('single_integrator') == 3, kinds\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr[-2000:]
