"""The simulator on the kinds registry and on scenario files (rdv/sim/scenario.py,
rdv sim --scenario): one vocabulary and one state layout with the world and the agents."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from rdv.cli import main as rdv
from rdv.comms.config import ConfigError
from rdv.kinds import KINDS, InitialPose
from rdv.scenario import SCENARIO_DIR, load_scenario, parse_scenario
from rdv.sim import DYNAMICS, SimConfig, run
from rdv.sim.scenario import config_from_scenario

pytestmark = pytest.mark.unit


def test_the_simulator_runs_every_kind_with_a_body_under_its_one_name():
    assert set(DYNAMICS) == {"single_integrator", "double_integrator", "car",
                             "pointmass_aircraft"}
    with pytest.raises(ConfigError, match="'double' is now called 'double_integrator'"):
        SimConfig(dynamics="double")


def test_rdv_sim_points_an_old_kind_name_at_the_new_one(capsys):
    assert rdv(["sim", "--dynamics", "single", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'single_integrator'" in err and "--dynamics" in err


@pytest.mark.parametrize("kind, dim", [("single_integrator", 2), ("double_integrator", 3),
                                       ("car", 2), ("car", 3), ("pointmass_aircraft", 3)])
def test_the_simulator_keeps_the_worlds_state_layout(kind, dim):
    """Start poses become the very rows the world would create (kind.body.init), and the
    recorded state columns are the kind's layout."""
    body = KINDS[kind].body
    params = body.params({})
    poses = tuple(InitialPose(tuple(float(x) for x in 10.0 * np.arange(dim) + 7.0 * k),
                              heading=0.3 * k) for k in range(3))
    r = run(SimConfig(dynamics=kind, dim=dim, start=poses, max_steps=3, record_every=1,
                      body=params, dt_s=0.01))
    world_rows = np.stack([body.init(p, dim, params) for p in poses])
    np.testing.assert_array_equal(r.state_trajectory[0], world_rows)
    assert r.state_names == body.state_layout(dim).columns
    assert r.control_names == KINDS[kind].command_layout(dim).columns


def test_a_scenario_configures_the_simulator():
    scn = load_scenario("ten")
    config, left_out = config_from_scenario(scn)
    assert config.dynamics == "single_integrator" and config.dim == 2
    assert (config.eps_m, config.L, config.gain, config.dt_s) == (1.0, 1, 1.0, 0.01)
    assert (config.delta_m, config.hold_s) == (0.1, 1.0)
    assert config.max_steps == 30_000                        # timeout 300 s at dt 0.01
    assert config.start == tuple(a.pose for a in scn.agents)
    assert left_out == ["the control rate (10 Hz): the simulator's agents act every "
                        "dt = 0.01 s"]
    r = run(config)
    np.testing.assert_array_equal(r.initial_m, [a.pose.position for a in scn.agents])
    assert r.converged


def test_a_scenario_gives_the_kind_its_own_control_and_body_tables():
    scn = parse_scenario({
        "dim": 2, "world": {"dt": 0.005, "bodies": {"double_integrator": {
            "saturation_mps2": 2.0}}},
        "agent_defaults": {"kind": "double_integrator", "eps": 0.5, "L": 2, "gains": 0.8,
                           "control": {"b": 1.5, "Kd": 20.0}},
        "agents": [{"id": i, "position": [3.0 * i, 1.0 * i * i], "velocity": [0.0, 1.0]}
                   for i in range(4)]}, "t.toml")
    config, _ = config_from_scenario(scn)
    assert config.kind_params()[1].b == 1.5 and config.kind_params()[1].Kd == 20.0
    assert config.kind_params()[0].saturation_mps2 == 2.0
    r = run(config)
    assert r.summary()["b"] == 1.5 and r.summary()["Kd"] == 20.0
    np.testing.assert_array_equal(r.state_trajectory[0][:, 2:], np.tile([0.0, 1.0], (4, 1)))
    assert r.control_max_abs.max() <= 2.0 + 1e-12            # the body's saturation


def test_what_a_scenario_says_that_the_simulator_cannot_do_is_named():
    _, left_out = config_from_scenario(load_scenario("lossy"))
    assert any("network impairment (loss 0.3, delay 1 s, jitter 0.1 s)" in w for w in left_out)
    for name, what in (("mixed", "one setting for the whole swarm"),
                       ("aircraft", "flies a MAVLink vehicle")):
        with pytest.raises(ConfigError, match=what) as err:
            config_from_scenario(load_scenario(name))
        assert f"{name}.toml" in str(err.value)


def test_a_late_join_is_named(tmp_path):
    f = tmp_path / "late.toml"
    f.write_text(textwrap.dedent("""
        [[agents]]
        id = 0
        position = [0.0, 0.0]
        [[agents]]
        id = 1
        position = [5.0, 0.0]
        join_at = 2.0
    """))
    _, left_out = config_from_scenario(load_scenario(f))
    assert any("late joins (agents 1)" in w for w in left_out)


@pytest.mark.filterwarnings("ignore::rdv.comms.config.SettingsWarning")   # the control rate
def test_the_worlds_physics_bounds_are_named_when_set_and_change_nothing(tmp_path):
    """The world bounds what agents it cannot trust send it; the simulator's commands are
    its own. A scenario that sets the bounds is told so, and its run is the same."""
    from rdv.api import simulate_scenario

    text = (SCENARIO_DIR / "ten.toml").read_text()
    f = tmp_path / "bounded.toml"
    f.write_text(text.replace("[world]", "[world]\nmax_body_speed = 0.5\nextent = 20.0"))
    _, left_out = config_from_scenario(load_scenario(f))
    assert any("physics bounds (max_body_speed 0.5 m/s, extent 20 m)" in w for w in left_out)
    assert not any("physics bounds" in w for w in config_from_scenario(load_scenario("ten"))[1])
    a, b = simulate_scenario(load_scenario(f)), simulate_scenario(load_scenario("ten"))
    assert a.final_m.tobytes() == b.final_m.tobytes() and a.steps == b.steps


def test_rdv_sim_takes_a_scenario_and_says_what_it_leaves_out(capsys):
    assert rdv(["sim", "--scenario", "lossy", "--no-progress", "--json", "-"]) == 0
    out = capsys.readouterr()
    s = json.loads(out.out)
    assert s["n_agents"] == 10 and s["gain"] == 0.5 and s["converged"]
    assert "warning" in out.err and "network impairment" in out.err
    assert rdv(["sim", "--scenario", "ten", "--eps", "2", "--no-progress"]) == 2
    assert "--eps" in capsys.readouterr().err
