"""Scenario files: the shipped ones load; every error names the file and the field; the
CLI turns a bad scenario into one line and exit status 2."""

from __future__ import annotations

import math
import textwrap

import pytest

from rdv.cli import main as rdv
from rdv.comms.config import ConfigError
from rdv.scenario import find_scenario, load_scenario, shipped_scenarios
from rdv.world.core import world_params

pytestmark = pytest.mark.unit

GOOD = """
name = "t"
[agent_defaults]
eps = 0.5
[[agents]]
id = 0
position = [0.0, 0.0]
[[agents]]
id = 1
position = [3.0, 4.0]
eps = 2.0
L = 2
gains = [1.0, 0.5]
join_at = 2.5
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_shipped_scenarios_load():
    names = {p.stem for p in shipped_scenarios()}
    assert {"ten", "thirty", "lossy"} <= names
    ten = load_scenario("ten")
    assert len(ten.agents) == 10 and all(a.params.kind == "single_integrator"
                                         for a in ten.agents)
    assert len(load_scenario("thirty").agents) == 30
    lossy = load_scenario("lossy")
    assert lossy.impairment.loss == 0.3 and lossy.impairment.delay_s == 1.0
    assert all(a.params.impairment == lossy.impairment for a in lossy.agents)
    for p in shipped_scenarios():
        load_scenario(p)


def test_fields_defaults_and_overrides(tmp_path):
    s = load_scenario(write(tmp_path, GOOD))
    a0, a1 = s.agents
    assert (a0.params.eps_m, a0.params.L, a0.params.gains) == (0.5, 1, (1.0,))
    assert (a1.params.eps_m, a1.params.L, a1.params.gains) == (2.0, 2, (1.0, 0.5))
    assert a1.join_at_s == 2.5 and a1.pose.position == (3.0, 4.0)
    assert s.metrics_eps_m == 0.5 and math.isinf(s.impairment.range_m)
    wp = world_params(s)
    assert wp.bodies[1].join_at_s == 2.5 and wp.dim == 2


def test_random_agents_are_reproducible(tmp_path):
    text = "[random_agents]\ncount = 5\nbox = [10.0, 20.0]\nseed = 4\nfirst_id = 10\n"
    s1 = load_scenario(write(tmp_path, text, "a.toml"))
    s2 = load_scenario(write(tmp_path, text, "b.toml"))
    assert s1.ids == (10, 11, 12, 13, 14)
    assert [a.pose for a in s1.agents] == [a.pose for a in s2.agents]
    assert all(10.0 <= x <= 20.0 for a in s1.agents for x in a.pose.position)


@pytest.mark.parametrize(("text", "field"), [
    (GOOD.replace("eps = 2.0", "eps = -1.0"), "agents[1].eps"),
    (GOOD.replace("L = 2", "L = 0"), "agents[1].L"),
    (GOOD.replace("gains = [1.0, 0.5]", "gains = [1.0, 0.5, 0.2]"), "agents[1].gains"),
    (GOOD.replace("position = [3.0, 4.0]", "position = [3.0]"), "agents[1].position"),
    (GOOD.replace("position = [3.0, 4.0]", 'position = [3.0, "x"]'), "agents[1].position"),
    (GOOD.replace("id = 1", "id = 0"), "agents[1].id"),
    (GOOD.replace("id = 1", "id = -3"), "agents[1].id"),
    (GOOD.replace("join_at = 2.5", "joint_at = 2.5"), "agents[1].joint_at"),
    (GOOD.replace("eps = 0.5", 'kind = "hovercraft"'), "agent_defaults.kind"),
    (GOOD + "[impairment]\nloss = 1.5\n", "impairment.loss"),
    (GOOD + "[impairment]\nrange = 0.0\n", "impairment.range"),
    (GOOD + "[impairment.gilbert_elliott]\np_gb = 0.1\n", "impairment.gilbert_elliott.p_bg"),
    (GOOD + "[world]\ndt = 0\n", "world.dt"),
    (GOOD + "[world]\nsped = 1\n", "world.sped"),
    (GOOD + "[convergence]\ndelta = -0.1\n", "convergence.delta"),
    ("dim = 5\n" + GOOD, "dim"),
    (GOOD + "[random_agents]\ncount = 3\n", "random_agents.first_id"),
    ("extra = 1\n" + GOOD, "extra"),
    (GOOD + "extra = 1\n", "agents[1].extra"),
    ("name = 'empty'\n", "agents"),
    ("[[agents]]\nid = 0\n", "agents[0].position"),
    ("[[agents]]\nid = 0\nposition = [0.0, 0.0]\nrate = 0.0\n", "agents[0].rate"),
    ("[[agents]]\nid = 0\nposition = [0.0, 0.0]\ncontrol_rate = 1.0\n",
     "agents[0].control_rate"),
    ("[[agents]]\nid = 0\nposition = [0.0, 0.0]\n[agents.control]\nx = 1\n",
     "agents[0].control.x"),
    ("[[agents]]\nid = 0\nposition = [0.0, 0.0]\njoin_at = 1.0\n", "agents"),
])
def test_errors_name_the_file_and_the_field(tmp_path, text, field):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    assert info.value.field == field
    assert str(info.value).startswith(f"{p}: {field}: ")
    assert "\n" not in str(info.value)


def test_not_toml_and_missing_file(tmp_path):
    p = write(tmp_path, "this is = = not toml")
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    assert str(p) in str(info.value)
    with pytest.raises(ConfigError):
        find_scenario(tmp_path / "nope.toml")


def test_cli_prints_one_line_and_exits_2(tmp_path, capsys):
    p = write(tmp_path, GOOD.replace("eps = 2.0", "eps = -1.0"))
    assert rdv(["up", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agents[1].eps" in err[0] and str(p) in err[0]
    assert rdv(["world", "--swarm", "x", "--scenario", str(p)]) == 2
    assert rdv(["agent", "--swarm", "x", "--id", "0", "--scenario", str(p)]) == 2
    assert rdv(["agent", "--swarm", "x", "--id", "0", "--eps", "-2"]) == 2
    assert "--eps" in capsys.readouterr().err
    assert rdv(["agent", "--swarm", "bad/name", "--id", "0"]) == 2
    assert rdv(["agent", "--swarm", "x", "--ids", "5-1"]) == 2
    assert rdv(["netem", "--swarm", "x", "--loss", "2"]) == 2


def test_loading_an_aircraft_scenario_does_not_import_jsbsim():
    """Every process loads the scenario; only the bridge flies JSBSim."""
    import subprocess
    import sys

    code = ("import sys, rdv.scenario as s; sc = s.load_scenario('aircraft'); "
            "assert sc.vehicle_agents and sc.vehicle_agents[0].vehicle.backend == 'jsbsim'; "
            "sys.exit(3 if 'jsbsim' in sys.modules else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr[-2000:] or "jsbsim was imported"


SIZED = """
name = "sized"
[world.radius]
car = 0.3
single_integrator = 0.2
[separation]
gap = 0.1
[agent_defaults]
eps = 3.0
control_rate = 20.0
[[agents]]
id = 0
position = [0.0, 0.0]
[[agents]]
id = 1
position = [2.0, 0.0]
radius = 0.25
[[agents]]
id = 2
position = [0.0, 2.0]
kind = "car"
"""


def test_sizes_per_kind_and_per_agent_and_the_distance_kept(tmp_path):
    s = load_scenario(write(tmp_path, SIZED))
    assert [a.radius_m for a in s.agents] == [0.2, 0.25, 0.3]
    assert s.sized and s.keep_m == pytest.approx(0.7)            # 2·0.3 + 0.1
    assert all(a.params.keep_m == pytest.approx(0.7) for a in s.agents)
    assert s.gather_radius_m == pytest.approx(0.35 * math.sqrt(6.0))
    assert [b.radius_m for b in world_params(s).bodies] == [0.2, 0.25, 0.3]
    given = load_scenario(write(tmp_path, SIZED + "[convergence]\ngather_radius = 1.5\n"))
    assert given.gather_radius_m == 1.5
    point = load_scenario("ten")
    assert not point.sized and point.gather_radius_m is None
    assert all(a.radius_m == 0.0 and a.params.keep_m is None for a in point.agents)


@pytest.mark.parametrize("change, field", [
    (("eps = 3.0", "eps = 0.5"), "agents[0].eps"),
    (("[[agents]]\nid = 1\nposition = [2.0, 0.0]", "[[agents]]\nid = 1\nposition = [0.3, 0.0]"),
     "agents"),
    (("single_integrator = 0.2", "single_integrator = -1"), "world.radius.single_integrator"),
    (("car = 0.3", "boat = 0.3"), "world.radius.boat"),
    (("gap = 0.1", "gap = 0.1\nspeed = 1"), "separation.speed"),
    (("gap = 0.1", "gap = 0.1\nrate = 25.0"), "agents[0].separation.rate"),   # γ·T ≥ 1
    (('name = "sized"', 'name = "sized"\ndim = 3'), "agents[0].position"),
])
def test_bad_sizes_name_the_field(tmp_path, change, field):
    text = SIZED.replace(*change)
    assert text != SIZED
    with pytest.raises(ConfigError) as info:
        load_scenario(write(tmp_path, text))
    assert info.value.field == field, str(info.value)


def test_sized_scenarios_live_in_the_plane(tmp_path):
    text = SIZED.replace('name = "sized"', 'name = "sized"\ndim = 3').replace(
        "[0.0, 0.0]", "[0.0, 0.0, 0.0]").replace("[2.0, 0.0]", "[2.0, 0.0, 0.0]").replace(
        "[0.0, 2.0]", "[0.0, 2.0, 0.0]").replace('kind = "car"', 'kind = "single_integrator"')
    with pytest.raises(ConfigError, match="plane") as info:
        load_scenario(write(tmp_path, text))
    assert info.value.field == "dim"


def test_generated_agents_with_a_size_are_drawn_apart(tmp_path):
    text = """
    [separation]
    gap = 0.5
    [agent_defaults]
    eps = 3.0
    radius = 0.5
    [random_agents]
    count = 25
    box = 10.0
    seed = 3
    """
    s = load_scenario(write(tmp_path, text))
    import numpy as np
    from scipy.spatial.distance import pdist

    X = np.array([a.pose.position for a in s.agents])
    assert pdist(X).min() >= 1.5
    assert [a.pose for a in load_scenario(write(tmp_path, text, "again.toml")).agents] == \
        [a.pose for a in s.agents]                                    # repeatable
    with pytest.raises(ConfigError, match="enlarge the box") as info:
        load_scenario(write(tmp_path, text.replace("count = 25", "count = 400")))
    assert info.value.field == "random_agents.box"


def test_a_priority_zone_that_cannot_hold_the_gathered_swarm_is_warned_about(tmp_path):
    assert load_scenario(write(tmp_path, SIZED)).warnings == ()     # ε = 3 > 2·R_g = 1.71
    small = load_scenario(write(tmp_path, SIZED.replace("eps = 3.0", "eps = 1.0")))
    assert len(small.warnings) == 1 and "agents 0,1,2: ε below 2·R_g = 1.71 m" in \
        small.warnings[0]
