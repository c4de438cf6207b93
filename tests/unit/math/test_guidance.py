"""Eqs. 3-4: the priority order and the guidance, on hand-checked cases and random swarms."""

from __future__ import annotations

import numpy as np
import pytest

from rdv.math import guidance as G
from rdv.math import kernels
from rdv.math.guidance import (
    guidance,
    guidance_and_neighbours,
    priority_order,
    select_priority_neighbours,
    swarm_guidance,
)

pytestmark = pytest.mark.unit


def P(*rows):
    return np.array(rows, dtype=float)


# --------------------------------------------------------------------------- hand-checked


def test_all_others_inside_eps_follow_the_farthest_first():
    own = np.zeros(2)
    others = P([0.5, 0.0], [0.0, 0.3], [-0.2, 0.0])
    assert priority_order(own, others, 1.0).tolist() == [0, 1, 2]  # farthest first
    np.testing.assert_array_equal(guidance(own, others, 1.0, 1), [0.5, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 1.0, 2), [0.5, 0.3])


def test_exactly_one_outside_eps_comes_first_then_farthest_inside():
    own = np.zeros(2)
    others = P([0.2, 0.0], [3.0, 0.0], [0.0, 0.5])
    assert priority_order(own, others, 1.0).tolist() == [1, 2, 0]
    np.testing.assert_array_equal(guidance(own, others, 1.0, 1), [3.0, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 1.0, 2), [3.0, 0.5])
    np.testing.assert_array_equal(guidance(own, others, 1.0, 3), [3.2, 0.5])


def test_outside_agents_nearest_first():
    own = np.zeros(2)
    others = P([5.0, 0.0], [0.0, 2.0], [0.1, 0.1], [-3.0, 0.0])
    # outside ε = 1: (0,2) d=2, (-3,0) d=3, (5,0) d=5; inside: (0.1,0.1)
    assert priority_order(own, others, 1.0).tolist() == [1, 3, 0, 2]
    np.testing.assert_array_equal(guidance(own, others, 1.0, 2), [-3.0, 2.0])


def test_coincident_agents_never_produce_nan():
    own = P([1.0, 1.0])[0]
    others = P([1.0, 1.0], [1.0, 1.0], [2.0, 1.0])
    # ε > 0: coincident agents are inside β (d = 0 ≤ ε), so they come last
    assert priority_order(own, others, 0.5).tolist() == [2, 0, 1]
    np.testing.assert_array_equal(guidance(own, others, 0.5, 1), [1.0, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 0.5, 3), [1.0, 0.0])
    # every agent at the same point
    u = guidance(own, P([1.0, 1.0], [1.0, 1.0]), 1.0, 2)
    assert np.isfinite(u).all()
    np.testing.assert_array_equal(u, [0.0, 0.0])


def test_eps_zero_is_the_conventional_protocol_even_for_coincident_agents():
    # eq. 2: the L nearest, coincident ones included (they contribute zero): stuck
    own = np.zeros(2)
    others = P([0.0, 0.0], [2.0, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 0.0, 1), [0.0, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 0.0, 2), [2.0, 0.0])


def test_three_dimensions():
    own = np.zeros(3)
    others = P([0.0, 0.0, 2.0], [1.0, 0.0, 0.0], [0.0, -4.0, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 0.5, 1), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(guidance(own, others, 1.5, 1), [0.0, 0.0, 2.0])
    np.testing.assert_array_equal(guidance(own, others, 1.5, 2), [0.0, -4.0, 2.0])
    # everything inside ε = 10: farthest first
    np.testing.assert_array_equal(guidance(own, others, 10.0, 1), [0.0, -4.0, 0.0])


def test_ties_are_broken_by_lower_index():
    own = np.zeros(2)
    others = P([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0])
    assert select_priority_neighbours(own, others, 0.5, 2).tolist() == [0, 1]
    assert select_priority_neighbours(own, others, 5.0, 2).tolist() == [0, 1]
    np.testing.assert_array_equal(guidance(own, others, 0.5, 2), [1.0, 1.0])


def test_gains_per_rank_and_L_beyond_the_table():
    own = np.zeros(2)
    others = P([2.0, 0.0], [0.0, 3.0])
    np.testing.assert_array_equal(guidance(own, others, 0.1, 2, [1.0, 0.5]), [2.0, 1.5])
    np.testing.assert_array_equal(guidance(own, others, 0.1, 1, 2.0), [4.0, 0.0])
    # L ≥ N − 1 means every agent: the per-rank gains beyond the table are unused
    u, used = guidance_and_neighbours(own, others, 0.1, 5, [1.0, 1.0, 9.0, 9.0, 9.0])
    np.testing.assert_array_equal(u, [2.0, 3.0])
    assert used.tolist() == [0, 1]


def test_no_neighbours_hold_still():
    u, used = guidance_and_neighbours(np.array([3.0, 4.0]), np.empty((0, 2)), 1.0, 1)
    np.testing.assert_array_equal(u, [0.0, 0.0])
    assert used.size == 0


@pytest.mark.parametrize(
    ("own", "others", "eps", "L", "gains", "match"),
    [
        (np.zeros(2), np.zeros((3, 3)), 1.0, 1, 1.0, "columns"),
        (np.zeros((1, 2)), np.zeros((3, 2)), 1.0, 1, 1.0, "own_position"),
        (np.zeros(2), np.zeros(3), 1.0, 1, 1.0, "2-D"),
        (np.zeros(2), np.array([[0.0, np.nan]]), 1.0, 1, 1.0, "non-finite"),
        (np.array([np.inf, 0.0]), np.zeros((1, 2)), 1.0, 1, 1.0, "non-finite"),
        (np.zeros(2), np.ones((2, 2)), -0.1, 1, 1.0, "eps"),
        (np.zeros(2), np.ones((2, 2)), float("nan"), 1, 1.0, "eps"),
        (np.zeros(2), np.ones((2, 2)), 1.0, 0, 1.0, "L"),
        (np.zeros(2), np.ones((2, 2)), 1.0, 1.5, 1.0, "L"),
        (np.zeros(2), np.ones((2, 2)), 1.0, 2, [1.0], "gains"),
        (np.zeros(2), np.ones((2, 2)), 1.0, 1, -1.0, "gains"),
    ],
)
def test_bad_input_raises_value_error_saying_what(own, others, eps, L, gains, match):
    with pytest.raises(ValueError, match=match):
        guidance(own, others, eps, L, gains)


def test_swarm_form_rejects_bad_input():
    with pytest.raises(ValueError, match="non-finite"):
        swarm_guidance(np.array([[0.0, 0.0], [np.nan, 1.0]]), 1.0, 1)
    with pytest.raises(ValueError, match="2-D"):
        swarm_guidance(np.zeros(4), 1.0, 1)


# --------------------------------------------------------------------------- eq. 2 reference


def _eq2_reference(X: np.ndarray, i: int, L: int) -> np.ndarray:
    """The conventional protocol written out directly: the L nearest others, summed."""
    d = np.linalg.norm(X - X[i], axis=1)
    d[i] = np.inf
    order = np.lexsort((np.arange(len(X)), d))[:L]
    return (X[order] - X[i]).sum(axis=0)


def test_eps_zero_matches_an_independent_eq2():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 10, (40, 2))
    for L in (1, 3, 7):
        for i in range(len(X)):
            np.testing.assert_allclose(guidance(X[i], np.delete(X, i, 0), 0.0, L),
                                       _eq2_reference(X, i, L), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- two forms agree


def _assert_forms_agree(X: np.ndarray, eps: float, L: int, gains, rows=None) -> None:
    """The one-agent form, the swarm form, and both of the swarm form's ways (all pairs
    in numpy for small swarms, the compiled tree search) agree bit for bit."""
    sg = swarm_guidance(X, eps, L, gains)
    g = G.check_gains(gains, L)
    ways = [sg, G._tree_swarm_guidance(X, eps, L, g)]
    if len(X) <= 2000:
        ways.append(G._dense_swarm_guidance(X, eps, L, g))
    for other in ways[1:]:
        assert np.array_equal(other.uc, sg.uc) and np.array_equal(other.distances,
                                                                  sg.distances)
        assert np.array_equal(other.neighbours, sg.neighbours)
        assert other.neighbours.dtype == sg.neighbours.dtype
    for i in range(len(X)) if rows is None else rows:
        u, used = guidance_and_neighbours(X[i], np.delete(X, i, 0), eps, L, gains)
        as_swarm = np.where(used >= i, used + 1, used)
        assert np.array_equal(u, sg.uc[i]), (i, u, sg.uc[i])
        assert np.array_equal(as_swarm, sg.neighbours[i]), (i, as_swarm, sg.neighbours[i])


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize(
    ("n", "L", "eps", "box"),
    [
        (200, 1, 1.0, 30.0),    # sparse: the table-1 setting
        (60, 3, 0.0, 30.0),     # conventional protocol
        (40, 5, 100.0, 30.0),   # everyone inside β: the convex-layer path
        (300, 2, 2.0, 10.0),
        (25, 40, 1.0, 5.0),     # L ≥ N − 1: all agents
        (300, 3, 1.0, 2.0),     # dense clusters
        (300, 4, 1.0, 0.7),     # fewer than L outside β for many agents
        (80, 3, 1.0, 1.6),      # mixed
    ],
)
def test_one_agent_and_swarm_forms_agree_exactly(n, L, eps, box, dim):
    rng = np.random.default_rng(n * 31 + L * 7 + dim)
    X = rng.uniform(0.0, box, (n, dim))
    X[5] = X[7]
    X[9] = X[7]  # three coincident agents
    _assert_forms_agree(X, eps, L, np.linspace(1.0, 2.0, L))


@pytest.mark.parametrize("eps", [0.0, 0.5, 1.0, 1.5, 30.0])
@pytest.mark.parametrize("L", [1, 2, 4, 7])
def test_forms_agree_on_a_lattice_full_of_ties(eps, L):
    grid = np.stack(np.meshgrid(np.arange(9.0), np.arange(7.0)), -1).reshape(-1, 2)
    _assert_forms_agree(grid, eps, L, 1.0)


@pytest.mark.parametrize("dim", [1, 4])
def test_forms_agree_in_other_dimensions(dim):
    rng = np.random.default_rng(dim)
    _assert_forms_agree(rng.uniform(0, 3, (70, dim)), 1.0, 2, 1.0)
    _assert_forms_agree(rng.uniform(0, 0.5, (70, dim)), 1.0, 2, 1.0)  # all inside β


def test_forms_agree_on_the_multithreaded_path():
    n = kernels.PARALLEL_MIN_AGENTS + 500
    rng = np.random.default_rng(11)
    X = rng.uniform(0, 30, (n, 2))
    rows = rng.choice(n, 60, replace=False)
    _assert_forms_agree(X, 1.0, 2, 1.0, rows=rows)
    _assert_forms_agree(rng.uniform(0, 0.5, (n, 2)), 1.0, 2, 1.0, rows=rows[:20])


def test_swarm_form_handles_tiny_swarms():
    assert swarm_guidance(np.zeros((1, 2)), 1.0, 1).uc.shape == (1, 2)
    sg = swarm_guidance(np.array([[0.0, 0.0], [2.0, 0.0]]), 1.0, 3)
    np.testing.assert_array_equal(sg.uc, [[2.0, 0.0], [-2.0, 0.0]])
    assert sg.neighbours.tolist() == [[1], [0]]


def test_swarm_form_at_scale_returns_finite_guidance():
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 300, (20_000, 2))
    sg = swarm_guidance(X, 1.0, 1)
    assert np.isfinite(sg.uc).all()
    assert (sg.distances[:, 0] > 1.0).all()  # the nearest agent outside β, for every agent


def test_small_swarms_never_load_the_compiled_kernels():
    """Up to DENSE_MAX_AGENTS the swarm form runs in numpy: a fresh interpreter that
    computes it never imports numba (which costs a process about a second)."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; from rdv.math.guidance import swarm_guidance, "
            "DENSE_MAX_AGENTS as n; swarm_guidance(np.random.default_rng(0).uniform(0, 9, "
            "(n, 2)), 1.0, 2); print('numba' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, check=True)
    assert r.stdout.strip() == "False", r.stdout + r.stderr


@pytest.mark.slow          # on a cold numba cache it compiles all five kernels (~7 s CPU)
def test_compile_all_covers_what_the_guidance_passes():
    """After kernels.compile_all(), the swarm form on a view (as a simulator passes its
    state) and in 2-D and 3-D compiles nothing more; the threaded variants are separate
    functions, so numba's cache (keyed by name and bytecode, not options) keeps both."""
    took = kernels.compile_all()
    assert set(took) == {"build_tree", "nearest_outside", "top_priority_all",
                         "nearest_outside (threads)", "top_priority_all (threads)"}
    dispatchers = (kernels._build, kernels._nearest_serial, kernels._top_serial)
    before = [len(k.signatures) for k in dispatchers]
    rng = np.random.default_rng(2)
    for dim in (2, 3):
        state = rng.uniform(0, 5, (300, 2 * dim))
        G._tree_swarm_guidance(state[:, :dim], 100.0, 3, np.ones(3))   # a view
    assert [len(k.signatures) for k in dispatchers] == before
    assert kernels._nearest_parallel.py_func.__qualname__ != \
        kernels._nearest_serial.py_func.__qualname__
    assert kernels._top_parallel.py_func.__qualname__ != kernels._top_serial.py_func.__qualname__
