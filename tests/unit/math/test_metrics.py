"""rdv/math/metrics.py against brute force and hand-checked cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.math import metrics

pytestmark = pytest.mark.unit



def _brute_pairwise(X):
    return np.linalg.norm(X[:, None, :] - X[None, :, :], axis=-1)


def _brute_dxm(X, eps):
    D = _brute_pairwise(X)
    best = 0.0
    for i in range(len(X)):
        out = D[i][(D[i] > eps) & (np.arange(len(X)) != i)]
        if out.size:
            best = max(best, out.min())
    return best


@pytest.mark.parametrize("dim", [1, 2, 3, 4])
@pytest.mark.parametrize("box", [30.0, 2.0])
def test_dxm_and_diameter_match_brute_force(dim, box):
    rng = np.random.default_rng(dim * 10 + int(box))
    X = rng.uniform(0, box, (150, dim))
    for eps in (0.0, 0.5, 1.0, 3.0, 100.0):
        assert metrics.dxm(X, eps) == pytest.approx(_brute_dxm(X, eps), rel=1e-12, abs=0)
    assert metrics.diameter(X) == pytest.approx(_brute_pairwise(X).max(), rel=1e-12)


@pytest.mark.parametrize(
    "X",
    [
        np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [5.0, 5.0]]),     # collinear
        np.zeros((6, 2)),                                                # coincident
        np.array([[0.0, 0.0], [3.0, 4.0]]),                              # N = 2
        np.array([[0.0, 0.0, 0.0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]),  # coplanar in 3-D
        np.array([[0.0, 0.0]]),                                          # one agent
        np.r_[np.zeros((50, 2)), [[1e-7, 0.0]]],                         # nearly degenerate
    ],
)
def test_diameter_degenerate_sets(X):
    expected = _brute_pairwise(X).max() if len(X) > 1 else 0.0
    assert metrics.diameter(X) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_dxm_large_swarm_path_matches_brute_force():
    rng = np.random.default_rng(8)
    X = rng.uniform(0, 20, (metrics.SMALL_SWARM + 400, 2))
    assert metrics.dxm(X, 1.0) == pytest.approx(_brute_dxm(X, 1.0), rel=1e-12)


def test_dxm_hand_checked():
    X = np.array([[0.0, 0.0], [0.5, 0.0], [4.0, 0.0]])
    # ε = 1: agent 0 → 4 (d = 4), agent 1 → 3.5, agent 2 → 3.5: d_xm = 4
    assert metrics.dxm(X, 1.0) == 4.0
    # ε = 0: nearest others: 0.5, 0.5, 3.5 → 3.5
    assert metrics.dxm(X, 0.0) == 3.5
    # everyone inside everyone's zone: no term at all
    assert metrics.dxm(X, 10.0) == 0.0


def test_convergence_index_is_the_last_exit_from_delta():
    assert metrics.convergence_index([5.0, 1.0, 0.05, 0.2, 0.05, 0.01], 0.1) == 4
    assert metrics.convergence_index([5.0, 0.05], 0.1) == 1
    assert metrics.convergence_index([0.01, 0.01], 0.1) == 0
    assert metrics.convergence_index([5.0, 0.05, 0.2], 0.1) is None
    assert metrics.convergence_index([], 0.1) is None


def test_path_lengths_and_travel_stats():
    traj = np.array([[[0.0, 0.0], [1.0, 1.0]],
                     [[3.0, 4.0], [1.0, 1.0]],
                     [[3.0, 0.0], [1.0, 2.0]]])
    lengths = metrics.path_lengths(traj)
    np.testing.assert_allclose(lengths, [9.0, 1.0])
    stats = metrics.travel_stats(lengths, traj[0], traj[-1])
    assert stats.dL_m == 5.0
    assert stats.Delta_m == 8.0
    np.testing.assert_allclose(stats.meeting_point_m, [2.0, 1.0])
    np.testing.assert_allclose(stats.centroid_initial_m, [0.5, 0.5])
    assert stats.offset_m == pytest.approx(np.hypot(1.5, 0.5))


# ----------------------------------------------------------------------------- bodies with a size


def test_contacts_hand_checked():
    X = np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0], [3.6, 0.0]])
    r = np.array([0.3, 0.3, 0.3, 0.3])
    c = metrics.contacts(X, r)
    assert c.pairs == ((0, 1),)                     # 0.5 < 0.6; 0.6 touching is no contact
    assert c.gaps == pytest.approx((-0.1,))
    assert c.min_gap_m == pytest.approx(-0.1)
    assert c.min_pair == (0, 1)
    far = metrics.contacts(X[[0, 2]], r[:2])
    assert far.pairs == () and far.min_gap_m == pytest.approx(2.4)
    assert metrics.contacts(X[:1], r[:1]).min_gap_m == math.inf


def test_contacts_tree_path_equals_the_dense_one(monkeypatch):
    rng = np.random.default_rng(3)
    X = rng.uniform(0.0, 30.0, size=(300, 2))
    r = rng.uniform(0.1, 0.6, size=300)
    tree = metrics.contacts(X, r)
    monkeypatch.setattr(metrics, "_DENSE_CONTACTS", 10_000)
    dense = metrics.contacts(X, r)
    assert tree.pairs == dense.pairs and len(tree.pairs) > 10
    assert tree.gaps == pytest.approx(dense.gaps)
    assert tree.min_gap_m == pytest.approx(dense.min_gap_m)


def test_gathering_radius_values_and_its_packing_bound():
    assert metrics.gathering_radius_m(2, 1.0) == pytest.approx(1.0)
    assert metrics.gathering_radius_m(20, 0.7) == pytest.approx(0.35 * math.sqrt(40.0))
    # It is never below what the best packings need (Specht's tables: N = 5, 19, 20).
    for n, ratio in ((2, 2.0), (5, 2.7013), (19, 4.8637), (20, 5.1223)):
        best_centres = 0.5 * (ratio - 1.0)          # per D: centres within (r_N − 1)·D/2
        assert metrics.gathering_radius_m(n, 1.0) > 1.2 * best_centres
    with pytest.raises(ValueError):
        metrics.gathering_radius_m(0, 1.0)


def test_gathered_needs_the_radius_and_no_contact():
    ring = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * np.pi, 6)[:-1]])
    ok = metrics.gathered(ring, np.full(5, 0.3), 1.0)
    assert ok.gathered and ok.radius_m == pytest.approx(1.0)
    np.testing.assert_allclose(ok.centre_m, [0.0, 0.0], atol=1e-12)
    assert not metrics.gathered(ring, np.full(5, 0.3), 0.99).gathered
    touching = metrics.gathered(ring, np.full(5, 0.6), 5.0)   # sides 1.18 < 1.2
    assert not touching.gathered and len(touching.contacts.pairs) == 5
    line = metrics.gathered(np.array([[0.0], [3.0]]), np.zeros(2), 1.5)
    assert line.gathered and line.centre_m == (1.5,)
    with pytest.raises(ValueError, match="plane"):
        metrics.gathered(np.zeros((2, 3)), np.zeros(2), 1.0)
