"""The whole-swarm simulator on the protocol's headline cases (single integrators)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from rdv.comms.config import ConfigError
from rdv.sim.core import SimConfig, initial_positions, load_positions, run

pytestmark = pytest.mark.unit


def test_priority_protocol_converges_with_one_neighbour():
    r = run(SimConfig(n_agents=200, box_m=30.0, eps_m=1.0, L=1, seed=1))
    s = r.summary()
    assert r.converged and not r.stalled
    assert s["diameter_final"] <= 0.1
    assert s["Tc_steps"] == r.steps and s["Tc_time"] == pytest.approx(r.steps * 0.02)
    # the meeting point lies inside the initial convex hull
    assert Delaunay(r.initial_m).find_simplex(np.asarray(s["meeting_point"])) >= 0
    assert s["dxm_max"] >= s["dxm_initial"] > 1.0


def test_conventional_protocol_with_one_neighbour_does_not_converge():
    r = run(SimConfig(n_agents=50, box_m=30.0, eps_m=0.0, L=1, seed=0, max_steps=20_000))
    assert not r.converged
    assert r.stalled  # pairs converge onto each other and the swarm stops shrinking
    assert r.summary()["Tc_steps"] is None
    assert r.diameter_m[-1] > 10.0


def test_rk4_converges_and_is_deterministic():
    cfg = SimConfig(n_agents=60, box_m=10.0, eps_m=1.0, L=2, seed=4, integrator="rk4")
    a, b = run(cfg), run(cfg)
    assert a.converged
    np.testing.assert_array_equal(a.final_m, b.final_m)


def test_single_integrator_euler_hull_never_grows():
    r = run(SimConfig(n_agents=100, box_m=20.0, eps_m=1.0, L=3, seed=2))
    assert (np.diff(r.diameter_m) <= 1e-12).all()


def test_three_dimensions_converge():
    r = run(SimConfig(n_agents=80, dim=3, box_m=10.0, eps_m=1.0, L=1, seed=3))
    assert r.converged and r.final_m.shape == (80, 3)


def test_init_files(tmp_path):
    X = np.random.default_rng(0).uniform(0, 5, (12, 3))
    np.save(tmp_path / "x.npy", X)
    np.savetxt(tmp_path / "x.csv", X, delimiter=",")
    for f in ("x.npy", "x.csv"):
        got = initial_positions(SimConfig(init_path=tmp_path / f))
        np.testing.assert_allclose(got, X)
    with pytest.raises(ConfigError, match="--dim is 2"):
        load_positions(tmp_path / "x.csv", dim=2)
    (tmp_path / "bad.csv").write_text("1,2\n3,nan\n")
    with pytest.raises(ConfigError, match="non-finite"):
        load_positions(tmp_path / "bad.csv")
    with pytest.raises(ConfigError, match="no such file"):
        load_positions(tmp_path / "missing.npy")


@pytest.mark.parametrize(("kw", "field"), [({"eps_m": -1.0}, "eps"), ({"L": 0}, "L"),
                                           ({"dt_s": 0.0}, "dt"), ({"integrator": "x"},
                                                                   "integrator")])
def test_config_validation_names_the_field(kw, field):
    with pytest.raises(ConfigError) as err:
        SimConfig(**kw)
    assert err.value.field == field
