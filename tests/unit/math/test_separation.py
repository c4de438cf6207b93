"""The separation barrier (rdv.math.separation) on cases small enough to check by hand:
two and three agents, an overlap, a squeeze, a car's safe speeds, the double
integrator's brake; and the projection against a brute-force optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.math.guidance import guidance_and_neighbours
from rdv.math.metrics import contacts, gathered, gathering_radius_m
from rdv.math.separation import (
    Separation,
    brake,
    clearance,
    keep_separation,
    safe_speeds,
    swarm_clearances,
)

pytestmark = pytest.mark.unit

SEP = Separation(keep_m=1.0, rate_per_s=2.0)        # D = 1 m, γ = 2 /s: γ/2 = 1


def test_two_agents_constraint_and_projection_by_hand():
    c = clearance(np.zeros(2), np.array([[2.0, 0.0]]), SEP)
    np.testing.assert_allclose(c.normals, [[-1.0, 0.0]])
    np.testing.assert_allclose(c.bounds, [-1.0])              # −(γ/2)(d − D) = −(2 − 1)
    # Towards the neighbour at 3 m/s: only 1 m/s of closing is allowed.
    np.testing.assert_allclose(keep_separation(np.array([3.0, 0.0]), c), [1.0, 0.0])
    # The tangential part is kept.
    np.testing.assert_allclose(keep_separation(np.array([3.0, 4.0]), c), [1.0, 4.0])
    # Safe guidance is untouched (moving away; closing slowly enough).
    for uc in ([-1.0, 0.0], [0.5, -2.0], [1.0, 0.0]):
        np.testing.assert_array_equal(keep_separation(np.array(uc), c), uc)


def test_two_agents_close_on_each_other_exactly_as_the_barrier_says():
    """Both follow each other (eq. 4, L = 1, a = 1) from 3 m apart: each closes at
    (γ/2)·h, so with Euler steps h_{k+1} = (1 − γ·dt)·h_k exactly, never below 0."""
    X = np.array([[0.0, 0.0], [3.0, 0.0]])
    dt = 0.1
    for k in range(1, 31):
        U = []
        for i in range(2):
            other = X[[1 - i]]
            uc, _ = guidance_and_neighbours(X[i], other, 0.0, 1)
            U.append(keep_separation(uc, clearance(X[i], other, SEP)))
        X = X + dt * np.array(U)
        h = float(np.linalg.norm(X[1] - X[0])) - 1.0
        assert h == pytest.approx(2.0 * 0.8 ** k, rel=1e-12)
    assert float(np.linalg.norm(X[1] - X[0])) > 1.0


def test_three_agents_two_constraints_active():
    nb = np.array([[1.5, 0.0], [0.0, 1.5]])
    c = clearance(np.zeros(2), nb, SEP)
    np.testing.assert_allclose(c.bounds, [-0.5, -0.5])
    np.testing.assert_allclose(keep_separation(np.array([2.0, 2.0]), c), [0.5, 0.5])
    np.testing.assert_allclose(keep_separation(np.array([2.0, -1.0]), c), [0.5, -1.0])
    # Aimed between them, the nearest safe velocity stops at the corner of both.
    np.testing.assert_allclose(keep_separation(np.array([3.0, 1.0]), c), [0.5, 0.5])


def test_an_overlap_pushes_apart_and_a_squeeze_closes_on_nobody():
    c = clearance(np.zeros(2), np.array([[0.5, 0.0]]), SEP)          # h = −0.5
    np.testing.assert_allclose(keep_separation(np.zeros(2), c), [-0.5, 0.0])
    squeeze = clearance(np.zeros(2), np.array([[0.5, 0.0], [-0.5, 0.0]]), SEP)
    np.testing.assert_allclose(keep_separation(np.array([1.0, 1.0]), squeeze), [0.0, 1.0])


def test_coincident_neighbour_has_a_fixed_direction():
    c = clearance(np.array([1.0, 1.0]), np.array([[1.0, 1.0]]), SEP)
    np.testing.assert_allclose(c.normals, [[1.0, 0.0]])
    assert np.isfinite(keep_separation(np.array([-2.0, 0.0]), c)).all()


def test_projection_is_the_nearest_safe_velocity_and_never_longer():
    from scipy.optimize import minimize

    rng = np.random.default_rng(7)
    for _ in range(200):
        k = int(rng.integers(1, 6))
        ang = rng.uniform(-math.pi, math.pi, k)
        dist = rng.uniform(1.0, 2.5, k)              # every h ≥ 0
        nb = np.column_stack([dist * np.cos(ang), dist * np.sin(ang)])
        c = clearance(np.zeros(2), nb, SEP)
        uc = rng.normal(size=2) * 3.0
        U = keep_separation(uc, c)
        assert (c.slack(U) >= -1e-9).all()
        assert np.linalg.norm(U) <= np.linalg.norm(uc) + 1e-12
        best = minimize(lambda x, uc=uc: ((x - uc) ** 2).sum(), np.zeros(2),
                        constraints=[{"type": "ineq", "fun": lambda x, c=c: c.slack(x)}],
                        method="SLSQP", options={"ftol": 1e-12, "maxiter": 200})
        assert ((U - uc) ** 2).sum() <= best.fun + 1e-7


def test_safe_speeds_along_a_heading():
    nb = np.array([[1.5, 0.0], [-2.0, 0.0], [0.0, 1.5]])   # ahead, behind, abeam
    lo, hi = safe_speeds(np.array([1.0, 0.0]), clearance(np.zeros(2), nb, SEP))
    assert (lo, hi) == pytest.approx((-1.0, 0.5))
    assert safe_speeds(np.array([0.0, 1.0]), clearance(np.zeros(2), nb[:1], SEP)) == \
        (-math.inf, math.inf)
    # Overlapping both ahead and behind: only standing still is left.
    pinched = clearance(np.zeros(2), np.array([[0.5, 0.0], [-0.5, 0.0]]), SEP)
    lo, hi = safe_speeds(np.array([1.0, 0.0]), pinched)
    assert lo <= 0.0 <= hi


def test_brake_acts_only_on_the_unsafe_part_of_the_velocity():
    c = clearance(np.zeros(2), np.array([[1.5, 0.0]]), SEP)     # b = −0.5
    np.testing.assert_allclose(brake(np.array([2.0, 1.0]), c, 10.0), [-15.0, 0.0])
    np.testing.assert_allclose(brake(np.array([0.4, 1.0]), c, 10.0), [0.0, 0.0])


def test_swarm_clearances_match_one_agent_at_a_time():
    X = np.array([[0.0, 0.0], [1.5, 0.0], [0.0, 3.0]])
    heard = X + 0.1
    rows = swarm_clearances(X, heard, SEP, reach_m=2.0)
    for i in range(3):
        others = [j for j in range(3) if j != i and np.linalg.norm(X[i] - heard[j]) <= 2.0]
        one = clearance(X[i], heard[others], SEP)
        np.testing.assert_array_equal(rows[i].normals, one.normals)
        np.testing.assert_array_equal(rows[i].bounds, one.bounds)


def test_three_single_integrators_gather_without_contact():
    """Three agents on the priority protocol (ε = 2.5 > D = 1) from a line: they end
    at rest, no closer than D, within the default gathering radius."""
    X = np.array([[0.0, 0.0], [4.0, 0.3], [9.0, -0.2]])
    radii = np.full(3, 0.45)                      # D = 2·0.45 + gap 0.1
    sep = Separation(keep_m=1.0, rate_per_s=2.0)
    dt = 0.05
    closest = math.inf
    for _ in range(2000):
        U = np.zeros_like(X)
        for i in range(3):
            others = np.delete(X, i, axis=0)
            uc, _ = guidance_and_neighbours(X[i], others, 2.5, 1)
            U[i] = keep_separation(uc, clearance(X[i], others, sep))
        X = X + dt * U
        closest = min(closest, contacts(X, radii).min_gap_m)
    assert closest > 0.0
    assert np.abs(U).max() < 1e-3
    check = gathered(X, radii, gathering_radius_m(3, 1.0))
    assert check.gathered, check
