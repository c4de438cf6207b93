"""The whole-swarm simulator with bodies with a size (beyond the paper): the point model
is the paper's protocol bit for bit, the barrier is the one agents run, contacts are
counted once per pair and episode, and five cars with a ±35° stop gather."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.comms.config import ConfigError
from rdv.kinds import KINDS
from rdv.math.dynamics import CarParams
from rdv.math.guidance import guidance_and_neighbours
from rdv.math.separation import Separation, clearance, keep_separation
from rdv.sim.core import SimConfig, run

pytestmark = pytest.mark.unit


def _by_hand(X: np.ndarray, steps: int, dt: float, eps: float,
             sep: Separation | None = None) -> np.ndarray:
    """Eq. 4 (L = 1, a = 1) for every agent from its table of the others, Euler steps,
    with the barrier if ``sep``: the agent process's computation."""
    out = [X.copy()]
    for _ in range(steps):
        U = np.zeros_like(X)
        for i in range(X.shape[0]):
            others = np.delete(X, i, axis=0)
            U[i] = guidance_and_neighbours(X[i], others, eps, 1)[0]
            if sep is not None:
                U[i] = keep_separation(U[i], clearance(X[i], others, sep))
        X = X + dt * U
        out.append(X.copy())
    return np.stack(out)


def test_the_point_model_is_the_papers_protocol_bit_for_bit():
    X0 = np.random.default_rng(4).uniform(0.0, 20.0, size=(20, 2))
    r = run(SimConfig(eps_m=1.0, L=1, dt_s=0.01, max_steps=300, record_every=1,
                      delta_m=1e-9, stall_window_s=0.0), X0)
    assert r.min_gap_m is None and not r.config.sized
    assert np.array_equal(r.trajectory_m, _by_hand(X0, 300, 0.01, 1.0))


def test_the_barrier_is_the_agents_and_three_agents_gather_without_contact():
    X0 = np.array([[0.0, 0.0], [4.0, 0.3], [9.0, -0.2]])
    cfg = SimConfig(eps_m=2.5, L=1, dt_s=0.05, max_steps=2000, record_every=1,
                    radius_m=0.45, gap_m=0.1, stall_window_s=0.0)
    r = run(cfg, X0)
    assert cfg.keep_m == pytest.approx(1.0)
    assert r.converged and not r.contact_events
    n = r.trajectory_m.shape[0] - 1
    assert np.array_equal(r.trajectory_m, _by_hand(X0, n, 0.05, 2.5, Separation(1.0, 2.0)))
    assert r.min_gap_m.min() >= 0.1 - 1e-9                    # the kept gap s
    assert r.enclosing_m[-1] <= r.gather_limit_m
    s = r.summary()
    assert s["contacts"] == 0 and s["gather_radius_m"] == r.gather_limit_m


def test_bodies_that_keep_no_gap_touch_once_per_pair():
    r = run(SimConfig(eps_m=0.5, L=1, dt_s=0.05, max_steps=200, radius_m=0.5,
                      gather_radius_m=0.01, stall_window_s=0.0),
            np.array([[0.0, 0.0], [3.0, 0.0]]))
    assert r.contact_events and [e[1:] for e in r.contact_events] == [(0, 1)]
    assert r.min_gap_m.min() < 0.0 and not r.converged


def test_five_cars_with_a_steering_stop_gather_without_contact():
    """Figs. 36-39's start (the unit circle, all heading +x, the Fig. 19 cycle), a ±35°
    stop, the gathering law, bodies of 0.15 m keeping 0.05 m apart."""
    ang = 2 * np.pi * np.arange(5) / 5
    real = CarParams(max_steer_rad=math.radians(35.0))
    control = KINDS["car"].control_params({"law": "gather", "max_steer_rad": math.radians(35)})
    r = run(SimConfig(dynamics="car", graph="cycle", dt_s=0.01, max_steps=3000, car=real,
                      control=control, radius_m=0.15, gap_m=0.05, hold_s=2.0, settle_s=5.0,
                      stall_window_s=0.0), np.column_stack([np.cos(ang), np.sin(ang)]))
    assert r.converged and not r.contact_events
    assert r.min_gap_m.min() >= 0.05 - 1e-3
    assert np.abs(r.state_trajectory[-1][:, 3]).max() == 0.0        # at rest at the end


def test_a_separation_needs_a_priority_zone_wider_than_it():
    with pytest.raises(ConfigError, match="must exceed the distance") as info:
        SimConfig(eps_m=0.5, radius_m=0.3, gap_m=0.1)
    assert info.value.field == "eps"
    SimConfig(eps_m=0.5, radius_m=0.3, gap_m=0.1, graph="cycle")   # a fixed graph: any ε
    with pytest.raises(ConfigError, match="γ·dt"):
        SimConfig(eps_m=2.0, radius_m=0.3, gap_m=0.1, keep_rate_per_s=200.0)
