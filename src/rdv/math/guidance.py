"""The priority nearest-neighbour rendezvous protocol (paper section II, eqs. 1-4).

Pure numpy (and scipy.spatial for the whole-swarm form); no I/O.

Symbols, as in the paper:

* ``X_i`` (M,)      position of agent i, metres.
* ε  (``eps_m``)    radius of the priority zone β_i = {X : |X − X_i| ≤ ε} (eq. 1).
                    Others with d_ij ≤ ε are *low* priority, d_ij > ε *high* priority.
* ``L``             number of priority neighbours that shape agent i's velocity.
* ``a_ij`` (gains)  positive gains, one scalar for all ranks or one per rank j = 1..L.
* ``Xp_ij``         the others in priority order (eq. 3).
* ``Uc_i`` (M,)     the guidance velocity, m/s (eq. 4):  Uc_i = Σ_{j≤L} a_ij (Xp_ij − X_i).

Priority order (eq. 3, with erratum 1 of the README's "Errata in the equations"): the
others *outside* β_i come first, nearest first; the others *inside* β_i follow, farthest
first.

ε = 0 means no priority zone, and eq. 4 is then exactly the conventional L-nearest
protocol of eq. 2, as section V states. (Read literally, the closed ball of eq. 1 with
ε = 0 would still hold exactly coincident agents, and in floating point a mutually
nearest pair does become exactly coincident once its gap contracts below one ulp; that
would quietly turn ε = 0 into ε = 0⁺ and make the conventional protocol converge.)

Determinism: ties in distance are broken by the index of the neighbour (lower first),
in both the outside and the inside part of the list. For ε > 0 an agent coincident with
X_i has d = 0 ≤ ε, so it comes last; in every case a coincident agent contributes
(Xp − X_i) = 0, and nothing divides by a distance, so coincidence never produces a NaN.

Two forms, which agree bit for bit (tests check this):

* :func:`guidance` / :func:`select_priority_neighbours` — one agent, from the table of
  what that agent heard. The agent process uses these.
* :func:`swarm_guidance` — all N agents at once. Candidates come from a k-d tree, so the
  memory is O(N·(Lo + L)) rather than O(N²); distances, ordering and the weighted sum
  are then computed by the very same helpers as the one-agent form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DENSE_MAX_AGENTS",
    "SwarmGuidance",
    "check_gains",
    "check_positions",
    "check_protocol_params",
    "guidance",
    "guidance_and_neighbours",
    "priority_order",
    "select_priority_neighbours",
    "swarm_guidance",
]

# Up to this many agents swarm_guidance ranks every pair in numpy, which costs about what
# the compiled search does (measured on a loaded 2-core machine, L = 1: 0.16 ms a step
# both at N = 50; 0.35 against 0.13 ms at N = 100), and spares the process the second it
# pays to load the compiled kernels.
DENSE_MAX_AGENTS = 64

# Candidate pairs handled together when the whole-swarm form ranks far candidates:
# bounds that path's temporary memory to about this many (row, candidate) pairs.
_BLOCK_ELEMENTS = 1 << 19


# --------------------------------------------------------------------------- validation


def check_positions(positions: np.ndarray, name: str = "positions", dim: int | None = None
                    ) -> np.ndarray:
    """Return ``positions`` as a float64 (K, M) array, or raise ValueError.

    ``dim`` pins M when given. K = 0 is allowed (an empty neighbour table).
    """
    arr = np.asarray(positions, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of shape (K, M); got shape {arr.shape}")
    if arr.shape[1] < 1:
        raise ValueError(f"{name} must have at least one column (M ≥ 1); got shape {arr.shape}")
    if dim is not None and arr.shape[1] != dim:
        raise ValueError(f"{name} has {arr.shape[1]} columns but the space has M = {dim}")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} contains a non-finite value (NaN or inf) at row {bad[0]}, "
                         f"column {bad[1]}")
    return arr


def check_protocol_params(eps_m: float, L: int) -> tuple[float, int]:
    """Validate ε ≥ 0 (finite) and integer L ≥ 1; return them as (float, int)."""
    try:
        eps = float(eps_m)
    except (TypeError, ValueError):
        raise ValueError(f"eps must be a number; got {eps_m!r}") from None
    if not np.isfinite(eps) or eps < 0.0:
        raise ValueError(f"eps (ε, the priority-zone radius) must be finite and ≥ 0; got {eps_m!r}")
    if isinstance(L, bool) or not isinstance(L, int | np.integer) or int(L) < 1:
        raise ValueError(f"L (number of priority neighbours) must be an integer ≥ 1; got {L!r}")
    return eps, int(L)


def check_gains(gains: float | np.ndarray, L: int, ranks: int | None = None) -> np.ndarray:
    """Return the per-rank gains a_j, j = 1..L, as a float64 (L,) array.

    ``gains`` is one positive scalar (the same a for every rank) or a sequence of L
    positive values, one per priority rank. With ``ranks`` (how many neighbours there
    are to rank at most), one scalar gives only min(L, ranks) of them: only those are
    ever used, and an L far beyond the swarm then costs nothing.
    """
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim == 0:
        g = np.full(L if ranks is None else max(1, min(L, ranks)), float(g))
    elif g.ndim != 1 or g.shape[0] != L:
        raise ValueError(f"gains must be a scalar or have one value per rank (length L = {L}); "
                         f"got shape {g.shape}")
    if not np.isfinite(g).all() or (g <= 0.0).any():
        raise ValueError(f"gains a_ij must be finite and > 0; got {g.tolist()}")
    return g


# --------------------------------------------------------------------------- shared kernels
# Both forms compute distances, order and sums with these, so they agree exactly.


def _distances(diff: list[np.ndarray]) -> np.ndarray:
    """|X_j − X_i| from per-dimension differences ``diff[k]`` (R, K), k = 0..M−1.

    Squares are summed in dimension order, so every caller gets the same bits.
    """
    sq = diff[0] * diff[0]
    for dk in diff[1:]:
        sq = sq + dk * dk
    return np.sqrt(sq)


def _outside(d: np.ndarray, eps: float) -> np.ndarray:
    """High priority (outside β_i): d > ε. With ε = 0 there is no priority zone at all,
    so even a coincident agent counts as outside and eq. 4 is exactly eq. 2."""
    return d > eps if eps > 0.0 else np.ones(d.shape, dtype=bool)


def _rank(d: np.ndarray, idx: np.ndarray, eps: float, L: int,
          is_self: np.ndarray | None = None) -> np.ndarray:
    """Positions of the first ``L`` candidates of each row in priority order (eq. 3).

    ``d`` (R, K) distances, ``idx`` (R, K) the candidates' indices (tie-breakers),
    ``is_self`` (R, K) marks the agent itself among its candidates (never chosen).
    Order: outside β (d > ε) nearest first, then inside β (d ≤ ε) farthest first; equal
    distances by lower index. Returns (R, min(L, K)) positions into the rows.

    The exact lexicographic sort runs only on a short list per row: a single float score,
    weakly monotone in the priority order, pre-selects with ``argpartition`` the few
    candidates that can rank among the first L (ties at the cut are all kept).
    """
    r, k = d.shape
    L = min(L, k)
    outside = _outside(d, eps)
    if k > 2 * L + 8:
        d_top = d.max(axis=1, initial=0.0, keepdims=True)
        score = np.where(outside, d, 2.0 * d_top + 1.0 - d)   # inside: after all outside
        if is_self is not None:
            score[is_self] = np.inf
        cut = np.partition(score, L - 1, axis=1)[:, L - 1:L]
        width = min(k, int((score <= cut).sum(axis=1).max()))
        short = np.argpartition(score, width - 1, axis=1)[:, :width]
    else:
        short = np.broadcast_to(np.arange(k), (r, k))
    d_s = np.take_along_axis(d, short, axis=1)
    group = np.where(np.take_along_axis(outside, short, axis=1), 0, 1)
    if is_self is not None:
        group[np.take_along_axis(is_self, short, axis=1)] = 2
    key_d = np.where(group == 0, d_s, -d_s)
    order = np.lexsort((np.take_along_axis(idx, short, axis=1), key_d, group), axis=-1)
    return np.take_along_axis(short, order[:, :L], axis=1)


def _weighted_sum(diff: list[np.ndarray], order: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Σ_j a_j (Xp_ij − X_i): the chosen differences weighted and summed rank by rank.

    ``diff[k]`` (R, K) per-dimension differences, ``order`` (R, J) the chosen positions
    in priority order, J ≤ len(gains). Returns (R, M). The fixed accumulation order makes
    the one-agent and whole-swarm forms agree bit for bit.
    """
    out = np.empty((order.shape[0], len(diff)))
    for k, dk in enumerate(diff):
        chosen = np.take_along_axis(dk, order, axis=1)
        acc = np.zeros(order.shape[0])
        for j in range(order.shape[1]):
            acc = acc + gains[j] * chosen[:, j]
        out[:, k] = acc
    return out


def _one_agent(own_position: np.ndarray, neighbour_positions: np.ndarray, eps_m: float,
               L: int) -> tuple[list[np.ndarray], np.ndarray, float, int]:
    """Validate one agent's inputs; return (per-dim differences (1, K), d (1, K), ε, L)."""
    own, neigh = _check_one(own_position, neighbour_positions)
    eps, L = check_protocol_params(eps_m, L)
    diff = [(neigh[:, k] - own[k])[None, :] for k in range(own.shape[0])]
    return diff, _distances(diff), eps, L


# --------------------------------------------------------------------------- one agent


def priority_order(own_position: np.ndarray, neighbour_positions: np.ndarray,
                   eps_m: float) -> np.ndarray:
    """Indices into ``neighbour_positions`` of all K neighbours in priority order (eq. 3).

    own_position (M,), neighbour_positions (K, M), metres. Returns an int (K,) array.
    """
    _, d, eps, _ = _one_agent(own_position, neighbour_positions, eps_m, 1)
    return _rank(d, _arange_row(d), eps, d.shape[1])[0]


def select_priority_neighbours(own_position: np.ndarray, neighbour_positions: np.ndarray,
                               eps_m: float, L: int) -> np.ndarray:
    """Indices of the first min(L, K) neighbours in priority order (Xp_i1 .. Xp_iL)."""
    _, d, eps, L = _one_agent(own_position, neighbour_positions, eps_m, L)
    return _rank(d, _arange_row(d), eps, L)[0]


def guidance_and_neighbours(own_position: np.ndarray, neighbour_positions: np.ndarray,
                            eps_m: float, L: int, gains: float | np.ndarray = 1.0
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Uc_i (eq. 4) and the indices of the neighbours it used, in priority order.

    own_position (M,) and neighbour_positions (K, M) in metres; returns Uc_i (M,) in m/s
    (for unit gains in 1/s) and an int (min(L, K),) index array. With no neighbours
    (K = 0) the guidance is zero: the agent holds still.
    """
    diff, d, eps, L = _one_agent(own_position, neighbour_positions, eps_m, L)
    g = check_gains(gains, L, ranks=d.shape[1])
    order = _rank(d, _arange_row(d), eps, L)
    return _weighted_sum(diff, order, g)[0], order[0]


def guidance(own_position: np.ndarray, neighbour_positions: np.ndarray, eps_m: float,
             L: int, gains: float | np.ndarray = 1.0) -> np.ndarray:
    """The guidance velocity Uc_i = Σ_{j≤L} a_ij (Xp_ij − X_i) of eq. 4, shape (M,)."""
    return guidance_and_neighbours(own_position, neighbour_positions, eps_m, L, gains)[0]


def _arange_row(d: np.ndarray) -> np.ndarray:
    return np.arange(d.shape[1])[None, :]


def _check_one(own_position: np.ndarray, neighbour_positions: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    own = np.asarray(own_position, dtype=np.float64)
    if own.ndim != 1 or own.shape[0] < 1:
        raise ValueError(f"own_position must be a 1-D array of shape (M,); got shape {own.shape}")
    if not np.isfinite(own).all():
        raise ValueError("own_position contains a non-finite value (NaN or inf)")
    neigh = np.asarray(neighbour_positions, dtype=np.float64)
    if neigh.size == 0:
        neigh = neigh.reshape(0, own.shape[0])
    return own, check_positions(neigh, "neighbour_positions", dim=own.shape[0])


# --------------------------------------------------------------------------- whole swarm


@dataclass(frozen=True)
class SwarmGuidance:
    """Result of :func:`swarm_guidance` for N agents and L' = min(L, N − 1) ranks.

    uc:          (N, M) guidance velocities Uc_i.
    neighbours:  (N, L') int indices of the agents each one used, in priority order.
    distances:   (N, L') their distances |Xp_ij − X_i|, metres.
    """

    uc: np.ndarray
    neighbours: np.ndarray
    distances: np.ndarray


def swarm_guidance(positions: np.ndarray, eps_m: float, L: int,
                   gains: float | np.ndarray = 1.0) -> SwarmGuidance:
    """Eq. 4 for every agent of the swarm at once.

    positions (N, M) metres. Returns a :class:`SwarmGuidance`. Row i equals, bit for bit,
    ``guidance_and_neighbours(positions[i], positions without row i, eps_m, L, gains)``
    with the neighbour indices mapped back to swarm indices.

    Up to ``DENSE_MAX_AGENTS`` agents, every pair is ranked in numpy (N × N: cheaper than
    loading the compiled kernels, which costs a process about a second, and their first
    compilation several). Beyond that, nothing O(N²) is held in memory, and in the common
    case nothing O(N²) is computed:

    1. A compiled k-d tree search finds each agent's L nearest agents outside β, skipping
       tree nodes that lie wholly inside β (none of them can be chosen) or wholly beyond
       the L-th candidate so far.
    2. An agent with fewer than L agents outside β needs all of those plus its farthest
       agents inside β: together, its L farthest agents (every outside agent is farther
       than every inside one). The k farthest points of a set lie on its first k convex
       layers, so only those are ranked, and a row is kept only if a bound proves that no
       agent left out could rank among them.
    3. Rows the convex layers cannot settle (degenerate sets, ties at the bound, M > 3) are
       ranked exactly against every agent, O(N) time and O(L) memory each.
    """
    X = check_positions(positions)
    eps, L = check_protocol_params(eps_m, L)
    g = check_gains(gains, L, ranks=X.shape[0] - 1)
    if X.shape[0] <= DENSE_MAX_AGENTS:
        return _dense_swarm_guidance(X, eps, L, g)
    return _tree_swarm_guidance(X, eps, L, g)


def _dense_swarm_guidance(X: np.ndarray, eps: float, L: int, g: np.ndarray) -> SwarmGuidance:
    """:func:`swarm_guidance` for a small swarm: every agent against every other (N × N),
    by the one-agent form's helpers, in numpy only (no compiled kernel to load)."""
    n, m = X.shape
    Lp = min(L, n - 1)
    if n < 2:
        return SwarmGuidance(np.zeros((n, m)), np.zeros((n, 0), dtype=np.intp),
                             np.zeros((n, 0)))
    diff = [X[:, k][None, :] - X[:, k][:, None] for k in range(m)]
    d = _distances(diff)
    order = _rank(d, np.broadcast_to(np.arange(n), (n, n)), eps, Lp,
                  is_self=np.eye(n, dtype=bool))
    return SwarmGuidance(_weighted_sum(diff, order, g), order.astype(np.intp),
                         np.take_along_axis(d, order, axis=1))


def _tree_swarm_guidance(X: np.ndarray, eps: float, L: int, g: np.ndarray) -> SwarmGuidance:
    """:func:`swarm_guidance` through the compiled k-d tree search (steps 1-3 there)."""
    n, m = X.shape
    Lp = min(L, n - 1)
    out = SwarmGuidance(np.zeros((n, m)), np.zeros((n, max(Lp, 0)), dtype=np.intp),
                        np.zeros((n, max(Lp, 0))))
    if n < 2:
        return out
    from rdv.math import kernels  # numba loads (or compiles) them here: only when needed

    # One memory layout for every caller (a simulator passes a view of its state): numba
    # compiles, caches and loads a kernel once per layout of its arguments.
    X = np.ascontiguousarray(X)

    cols = [np.ascontiguousarray(X[:, k]) for k in range(m)]
    tree = kernels.build_tree(X)
    found = np.zeros(n, dtype=np.intp)
    kernels.nearest_outside(X, tree, eps, Lp, out.neighbours, out.distances, found)
    near_rows = np.flatnonzero(found == Lp)
    _fill_uc(out, cols, near_rows, g)
    redo = _far_pass(out, X, cols, np.flatnonzero(found < Lp), eps, Lp, g)
    if redo.size:
        out.neighbours[redo], out.distances[redo] = _kernels_top_all(X, redo, eps, Lp)
        _fill_uc(out, cols, redo, g)
    return out


def _kernels_top_all(X: np.ndarray, rows: np.ndarray, eps: float, Lp: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    from rdv.math.kernels import top_priority_all

    idx = np.empty((rows.size, Lp), dtype=np.intp)
    d = np.empty((rows.size, Lp))
    top_priority_all(X, rows.astype(np.intp), eps, Lp, idx, d)
    return idx, d


def _fill_uc(out: SwarmGuidance, cols: list[np.ndarray], rows: np.ndarray, g: np.ndarray
             ) -> None:
    """Uc for ``rows`` from the neighbours already in ``out`` (eq. 4, rank by rank)."""
    idx = out.neighbours[rows]
    diff = [c[idx] - c[rows][:, None] for c in cols]
    out.uc[rows] = _weighted_sum(diff, np.broadcast_to(np.arange(idx.shape[1]), idx.shape), g)


def _far_pass(out: SwarmGuidance, X: np.ndarray, cols: list[np.ndarray], rows: np.ndarray,
              eps: float, Lp: int, g: np.ndarray) -> np.ndarray:
    """Rank the first L convex layers for each of ``rows`` (agents with fewer than L others
    outside β) and fill the rows that provably hold; return the others."""
    if rows.size == 0:
        return rows
    layers = _convex_layers(X, Lp + 1)
    if layers is None:
        return rows
    cand = np.concatenate(layers[:Lp])
    rest = layers[Lp]
    block = max(1, _BLOCK_ELEMENTS // max(cand.size, rest.size, 1))
    untrusted = []
    for start in range(0, rows.size, block):
        part = rows[start:start + block]
        diff = [c[cand][None, :] - c[part][:, None] for c in cols]
        d = _distances(diff)
        idx = np.broadcast_to(cand, d.shape)
        order = _rank(d, idx, eps, Lp, is_self=idx == part[:, None])
        chosen_d = np.take_along_axis(d, order, axis=1)
        # Every agent left out lies in the hull of the remaining layers, so no farther than
        # the farthest vertex of layer L + 1 (or nowhere, if none remain). A row holds if
        # some chosen agent is inside β (so fewer than L are outside) and every chosen one
        # is strictly farther than that bound.
        bound = np.full(part.size, -np.inf)
        if rest.size:
            bound = _distances([c[rest][None, :] - c[part][:, None] for c in cols]).max(axis=1)
        ok = (~_outside(chosen_d, eps).all(axis=1)
              & (chosen_d.min(axis=1) > bound * (1.0 + 1e-9) + 1e-12))
        keep = part[ok]
        out.uc[keep] = _weighted_sum(diff, order, g)[ok]
        out.neighbours[keep] = np.take_along_axis(idx, order, axis=1)[ok]
        out.distances[keep] = chosen_d[ok]
        untrusted.append(part[~ok])
    return np.concatenate(untrusted)


def _convex_layers(X: np.ndarray, count: int) -> list[np.ndarray] | None:
    """The first ``count`` convex layers (onion peeling) of X (N, M), as index arrays.

    When fewer than M + 2 points remain they form the last layer, and any layers after it
    are empty. Returns None where Qhull cannot help (M ∉ {2, 3}, or a degenerate set).
    """
    from scipy.spatial import ConvexHull, QhullError  # lazily: rdv.agent processes never need it

    n, m = X.shape
    if m not in (2, 3):
        return None
    remaining = np.arange(n)
    layers: list[np.ndarray] = []
    centred = X - X.mean(axis=0)
    while len(layers) < count:
        if remaining.size <= m + 1:
            layers.append(remaining)
            remaining = remaining[:0]
            continue
        try:
            vertices = ConvexHull(centred[remaining]).vertices
        except QhullError:
            return None
        layers.append(remaining[vertices])
        remaining = np.delete(remaining, vertices)
    return layers
