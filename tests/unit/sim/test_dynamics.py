"""The whole-swarm simulator with dynamical agents (rdv/sim/core.py, rdv/cli/sim.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rdv.cli import main as rdv
from rdv.comms.config import ConfigError
from rdv.math import metrics
from rdv.math.control import nadf_damping
from rdv.math.dynamics import CarParams
from rdv.math.guidance import guidance_and_neighbours, swarm_guidance
from rdv.sim.core import (
    SimConfig,
    _diameter,
    _heard_guidance,
    _small_swarm_guidance,
    load_graph,
    resolve_graph,
    run,
)

pytestmark = pytest.mark.unit

# Five agents, the Fig. 19 cycle: i follows i+1 mod 5.
X0 = np.array([[2.0, 1.0], [14.0, 3.0], [18.0, 12.0], [9.0, 17.0], [1.0, 10.0]])


def _cycle(**kw) -> SimConfig:
    base = dict(graph="cycle", dynamics="double_integrator", dt_s=0.005, delta_m=0.1,
                max_steps=12000, stall_window_s=10.0)
    base.update(kw)
    return SimConfig(**base)


def test_cycle_fast_path_is_the_agent_guidance_bit_for_bit():
    rng = np.random.default_rng(4)
    X = rng.normal(size=(7, 3)) * 10
    heard = X + rng.normal(size=X.shape)           # e.g. delayed positions
    nbrs = resolve_graph("cycle", 7)
    fast = _heard_guidance(X, heard, nbrs, 0.5, 1, 1.7)
    for i in range(7):
        ref, _ = guidance_and_neighbours(X[i], heard[nbrs[i]], 0.5, 1, 1.7)
        assert np.array_equal(fast[i], ref)


def test_small_swarm_diameter_shortcut_equals_metrics():
    rng = np.random.default_rng(6)
    for n in range(1, 17):
        for m in (1, 2, 3):
            X = rng.normal(size=(n, m)) * rng.uniform(0.01, 100)
            assert _diameter(X) == metrics.diameter(X)
    X = np.zeros((5, 2))                                            # all coincident
    assert _diameter(X) == metrics.diameter(X) == 0.0


@pytest.mark.parametrize("eps, L", [(0.0, 1), (1.0, 1), (3.0, 2), (50.0, 3)])
def test_small_swarm_guidance_equals_swarm_guidance(eps, L):
    rng = np.random.default_rng(7)
    for n in (2, 3, 5, 16):
        for m in (2, 3):
            X = rng.uniform(0, 10, size=(n, m))
            uc, nearest = _small_swarm_guidance(X, eps, L, 1.3)
            sg = swarm_guidance(X, eps, L, 1.3)
            assert np.array_equal(uc, sg.uc)
            assert np.array_equal(nearest, sg.distances[:, 0])


def test_protocol_with_delay_uses_agent_guidance():
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 10, size=(6, 2))
    heard = X + 0.3
    uc = _heard_guidance(X, heard, None, 1.0, 2, 1.0)
    for i in range(6):
        ref, _ = guidance_and_neighbours(X[i], np.delete(heard, i, axis=0), 1.0, 2, 1.0)
        assert np.array_equal(uc[i], ref)


def test_fig19_plain_damping_small_b_fails_nadf_succeeds():
    plain = run(_cycle(b=0.5, Kd=0.0, stall_window_s=0.0, max_steps=8000, dxm_every_s=10.0),
                X0)
    assert not plain.converged and plain.diverged                 # growing oscillation
    assert plain.diameter_m.max() > 1e3 * plain.diameter_m[0]
    nadf_small_b = run(_cycle(b=0.5, Kd=150.0), X0)
    assert nadf_small_b.converged
    nadf = run(_cycle(b=2.0, Kd=150.0), X0)
    assert nadf.converged and not nadf.diverged
    assert nadf.diameter_m.max() <= nadf.diameter_m[0] + 1e-9     # no overshoot of the group


def test_fig19_plain_damping_threshold_matches_linear_theory():
    """Ẍ = (P − I)X − bẊ on the 5-cycle is stable iff b² > (Im μ)²/(−Re μ) for
    μ = e^{2πi/5} − 1, i.e. b > √(1 + cos 72°) ≈ 1.144."""
    b_star = math.sqrt(1 + math.cos(2 * math.pi / 5))
    rates = {}
    for b in (b_star - 0.2, b_star + 0.3):
        r = run(_cycle(b=b, dt_s=0.02, max_steps=4000, stall_window_s=0.0, hold_s=0.0,
                       delta_m=1e-6, dxm_every_s=10.0), X0)
        d = r.diameter_m
        rates[b] = (math.log(d[-1]) - math.log(d[2000])) / 40.0
    lo, hi = sorted(rates)
    assert rates[lo] > 0.0 > rates[hi]


def test_nadf_lyapunov_derivative_eq42_nonpositive_and_matches_vd():
    """On a symmetric graph G = −∇V with V = ½ Σ_edges |X_i − X_j|², so eq. 41's V_d is
    an exact Lyapunov function and eq. 42 its exact derivative. Check along a run that
    eq. 42 is ≤ 0, that V_d never rises, and that ∫ eq. 42 dt matches ΔV_d."""
    ring = ((1, 4), (2, 0), (3, 1), (4, 2), (0, 3))
    b, Kd, dt = 0.5, 10.0, 0.002
    r = run(_cycle(graph=ring, b=b, Kd=Kd, dt_s=dt, max_steps=2500, record_every=1,
                   stall_window_s=0.0), X0)
    X = r.state_trajectory[:, :, :2]
    Vel = r.state_trajectory[:, :, 2:]
    uc = r.guidance_trajectory
    edges = [(i, j) for i, nb in enumerate(ring) for j in nb if i < j]
    V = sum(0.5 * ((X[:, i] - X[:, j]) ** 2).sum(axis=1) for i, j in edges)
    Vd = V + 0.5 * (Vel ** 2).sum(axis=(1, 2))
    un = np.stack([nadf_damping(Vel[k], uc[k]) for k in range(len(Vd))])
    rhs = -b * (Vel ** 2).sum(axis=(1, 2)) - Kd * (Vel * un).sum(axis=(1, 2))
    assert (rhs <= 1e-12).all()
    assert np.diff(Vd).max() <= 1e-6 * Vd[0]
    predicted = dt * rhs[:-1].sum()
    assert Vd[-1] - Vd[0] == pytest.approx(predicted, rel=0.02)
    assert Vd[-1] < 0.2 * Vd[0]


def test_saturation_bounds_applied_control():
    r = run(_cycle(b=2.0, Kd=150.0, saturation=1.0, max_steps=400), X0)
    assert r.effort_m.max() <= 1.0 + 1e-12
    assert r.command_max.max() > 5.0
    assert (np.abs(r.control_trajectory) <= 1.0 + 1e-12).all()
    assert r.summary()["max_control_effort"] <= 1.0


def test_delay_agents_hear_start_positions_first():
    r = run(_cycle(dynamics="single_integrator", delay_s=0.05, dt_s=0.01, max_steps=20,
                   record_every=1), X0)
    D = 5
    j = (np.arange(5) + 1) % 5
    for k in range(D):
        np.testing.assert_array_equal(r.guidance_trajectory[k],
                                      X0[j] - r.trajectory_m[k])
    k = D + 3
    np.testing.assert_array_equal(r.guidance_trajectory[k],
                                  r.trajectory_m[k - D][j] - r.trajectory_m[k])


def test_common_drift_gives_terminal_velocity_f_over_b():
    X = np.array([[0.0, 0.0], [1.0, 0.0]])
    r = run(SimConfig(dynamics="double_integrator", b=2.0, dt_s=0.01, max_steps=1500,
                      record_every=50, graph=((1,), (0,)), drift=((0.5, -1.0),), delta_m=1e-9,
                      stall_window_s=0.0), X)
    vel = r.state_trajectory[-1, :, 2:]
    np.testing.assert_allclose(vel, [[0.25, -0.5]] * 2, atol=1e-4)
    assert r.diameter_m[-1] < 1e-3


def test_linear_leader_steady_lag():
    """Single integrators on the cycle with agent 4 driven at v: each link lags v/a, so
    agent 0 (four links from the leader) ends 4v behind."""
    r = run(_cycle(dynamics="single_integrator", dt_s=0.01, max_steps=4000, leader_path="linear",
                   leader_speed_mps=0.2, gain=1.0, dxm_every_s=10.0), X0)
    s = r.summary()
    assert not r.stalled and r.steps == 4000                      # runs the full horizon
    assert s["tracking_error_final_m"] == pytest.approx(0.8, rel=0.02)
    lead = r.final_m[4]
    np.testing.assert_allclose(lead, X0[4] + [0.2 * 40.0, 0.0], atol=1e-9)


def test_cars_on_unit_circle_converge_with_wide_steering():
    ang = 2 * np.pi * np.arange(5) / 5
    X = np.column_stack([np.cos(ang), np.sin(ang)])
    r = run(SimConfig(dynamics="car", graph="cycle", K1=0.5, K2=10.0, dt_s=0.01,
                      delta_m=0.05, max_steps=3000, car=CarParams(max_steer_rad=1.5)), X)
    assert r.converged
    assert r.control_names == ("wheel_speed_radps", "steer_rad")


def test_aircraft_pair_respects_limits():
    X = np.array([[0.0, 0.0, 300.0], [400.0, 300.0, 300.0]])
    cfg = SimConfig(dynamics="pointmass_aircraft", dt_s=0.02, max_steps=1500, record_every=10,
                    graph=((1,), (0,)), eps_m=0.0, stall_window_s=0.0, dxm_every_s=10.0)
    r = run(cfg, X, initial_state=np.array([[20.0, 0.0, 0.0], [20.0, 0.0, math.pi]]))
    g = cfg.aircraft_gains
    assert np.abs(r.control_trajectory[:, :, 2]).max() <= g.bank_max_rad + 1e-12
    v = r.state_trajectory[:, :, 3]
    assert v.min() >= g.v_min_mps - 1.0 and v.max() <= g.v_max_mps + 1.0
    assert r.summary()["control_names"] == ["F_T_N", "F_N_N", "bank_rad"]


def test_config_rejects_bad_combinations(tmp_path):
    with pytest.raises(ConfigError, match="saturation"):
        SimConfig(dynamics="car", saturation=1.0)
    with pytest.raises(ConfigError, match="dt"):
        SimConfig(dynamics="double_integrator", Kd=150.0, dt_s=0.02)
    with pytest.raises(ConfigError, match="integrator"):
        SimConfig(dynamics="double_integrator", integrator="rk4")
    with pytest.raises(ConfigError, match="graph"):
        SimConfig(graph=str(tmp_path / "nope.txt"))
    with pytest.raises(ConfigError, match="graph"):
        resolve_graph(((0,),), 3)                                  # follows itself
    f = tmp_path / "g.txt"
    f.write_text("# i follows j\n0 1\n1, 2\n2 0 1\n")
    assert load_graph(f) == ((1,), (2,), (0, 1))


def test_cli_double_cycle_json(tmp_path, capsys):
    drift = tmp_path / "drift.csv"
    drift.write_text("0,1\n1,1\n-1,1\n-1,0\n0,-1\n")
    init = tmp_path / "init.csv"
    np.savetxt(init, X0, delimiter=",")
    out = tmp_path / "s.json"
    rc = rdv(["sim", "--init", str(init), "--graph", "cycle", "--dynamics", "double_integrator",
              "--b", "2", "--Kd", "150", "--dt", "0.005", "--max-steps", "300",
              "--saturation", "1", "--drift", str(drift), "--delay", "0.5",
              "--no-progress", "--json", str(out)])
    assert rc == 0
    s = json.loads(out.read_text())
    assert s["dynamics"] == "double_integrator" and s["Kd"] == 150.0 and s["graph"] == "cycle"
    assert s["delay_s"] == pytest.approx(0.5) and s["drift"] is True
    assert s["max_control_effort"] <= 1.0 + 1e-12
    assert s["diameter_max"] >= s["diameter_initial"]
    capsys.readouterr()
    assert rdv(["sim", "--dynamics", "car", "--saturation", "1", "--no-progress"]) == 2
    assert "saturation" in capsys.readouterr().err
    assert rdv(["sim", "--graph", str(tmp_path / "missing"), "--no-progress"]) == 2


def test_cli_default_single_keeps_old_keys(capsys):
    rc = rdv(["sim", "--agents", "30", "--max-steps", "200", "--no-progress", "--json", "-"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("converged", "stalled", "Tc_steps", "dxm_max", "diameter_final", "dL",
                "Delta", "meeting_point", "integrator"):
        assert key in s
    assert s["dynamics"] == "single_integrator" and "max_control_effort" in s
