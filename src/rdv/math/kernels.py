"""Compiled kernels for the whole-swarm form of eq. 3 (numba; pure, no I/O).

Imported lazily by :func:`rdv.math.guidance.swarm_guidance` only; the one-agent form never
needs them. Distances use exactly the arithmetic of ``rdv.math.guidance._distances``
(differences, squares summed in dimension order, then sqrt: each step a correctly rounded
IEEE 754 operation, with no fast-math contraction) and candidates are ordered exactly as
``rdv.math.guidance._rank`` orders them (group, then distance key, then index), so results
agree bit for bit with the one-agent form.

Two searches:

* :func:`nearest_outside` — the L nearest agents outside β_i for every agent, through a
  k-d tree whose nodes are skipped when they lie wholly inside β_i (none of them can be
  chosen) or wholly beyond the current L-th candidate. Dense clusters therefore cost
  about their boundary, not their size.
* :func:`top_priority_all` — the full priority order over every agent, O(N) per agent:
  the exact fallback.
"""

from __future__ import annotations

import types

import numpy as np
from numba import njit, prange

__all__ = ["KdTree", "build_tree", "nearest_outside", "top_priority_all"]

# Below this many agents a kernel runs on one thread: starting threads costs more than
# it saves, and on a busy machine waiting for a descheduled worker costs milliseconds.
PARALLEL_MIN_AGENTS = 4096

_LEAF_SIZE = 16
# Relative slack that makes the node bounds conservative against rounding: a node is
# skipped only when it is beyond doubt (the points themselves are always judged exactly).
_SLACK = 1e-9


@njit(cache=True, nogil=True)
def _before(g1: int, k1: float, i1: int, g2: int, k2: float, i2: int) -> bool:
    """Priority comparison: group (0 outside, 1 inside), then key, then index."""
    if g1 != g2:
        return g1 < g2
    if k1 != k2:
        return k1 < k2
    return i1 < i2


@njit(cache=True, nogil=True)
def _distance(X: np.ndarray, i: int, j: int) -> float:
    diff = X[j, 0] - X[i, 0]
    sq = diff * diff
    for k in range(1, X.shape[1]):
        diff = X[j, k] - X[i, k]
        sq = sq + diff * diff
    return np.sqrt(sq)


@njit(cache=True, nogil=True)
def _insert(count: int, L: int, g: int, kd: float, j: int, d: float, grp: np.ndarray,
            key: np.ndarray, idx: np.ndarray, dist: np.ndarray) -> int:
    """Insert candidate j into the sorted buffer of the best L; return the new count."""
    if count == L and not _before(g, kd, j, grp[L - 1], key[L - 1], idx[L - 1]):
        return count
    pos = count if count < L else L - 1
    while pos > 0 and _before(g, kd, j, grp[pos - 1], key[pos - 1], idx[pos - 1]):
        grp[pos] = grp[pos - 1]
        key[pos] = key[pos - 1]
        idx[pos] = idx[pos - 1]
        dist[pos] = dist[pos - 1]
        pos -= 1
    grp[pos] = g
    key[pos] = kd
    idx[pos] = j
    dist[pos] = d
    return count + 1 if count < L else count


def _top_priority_all(X: np.ndarray, rows: np.ndarray, eps: float, L: int,
                     out_idx: np.ndarray, out_d: np.ndarray) -> None:
    """For each agent ``rows[r]``, its first L others in priority order over all of X.

    X (N, M) positions; rows (R,) agent indices; fills out_idx (R, L) with swarm indices
    and out_d (R, L) with distances. Requires L ≤ N − 1. Outside β (d > ε, or every other
    agent when ε = 0) nearest first, then inside β farthest first; ties by lower index.
    """
    n = X.shape[0]
    for r in prange(rows.shape[0]):
        i = rows[r]
        grp = np.empty(L, dtype=np.int64)
        key = np.empty(L, dtype=np.float64)
        count = 0
        for j in range(n):
            if j == i:
                continue
            d = _distance(X, i, j)
            g = 0 if (eps == 0.0 or d > eps) else 1
            count = _insert(count, L, g, d if g == 0 else -d, j, d, grp, key,
                            out_idx[r], out_d[r])


class KdTree:
    """Arrays of a k-d tree over X (N, M), built by :func:`build_tree`.

    perm (N,) point indices in leaf order; for node q: start[q]:end[q] its slice of perm,
    left[q]/right[q] its children (−1 for a leaf), lo[q]/hi[q] (M,) its bounding box.
    """

    def __init__(self, perm, start, end, left, right, lo, hi) -> None:
        self.perm, self.start, self.end = perm, start, end
        self.left, self.right, self.lo, self.hi = left, right, lo, hi


@njit(cache=True, nogil=True)
def _select(X: np.ndarray, perm: np.ndarray, s: int, e: int, k: int, dim: int) -> None:
    """Reorder perm[s:e] in place so that perm[k] holds the point whose coordinate ``dim``
    would be k-th in sorted order, with none greater before it and none smaller after it
    (Hoare's selection, median-of-three pivot: O(e − s) expected, no sort)."""
    lo, hi = s, e - 1
    while lo < hi:
        a, b, c = X[perm[lo], dim], X[perm[(lo + hi) // 2], dim], X[perm[hi], dim]
        pivot = max(min(a, b), min(max(a, b), c))
        i, j = lo, hi
        while i <= j:
            while X[perm[i], dim] < pivot:
                i += 1
            while X[perm[j], dim] > pivot:
                j -= 1
            if i <= j:
                t = perm[i]
                perm[i] = perm[j]
                perm[j] = t
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return


@njit(cache=True, nogil=True)
def _build(X: np.ndarray, leaf_size: int):
    """The tree's arrays: each node split at the median of its widest axis. Scalar loops
    only (a selection, no sort, no fancy indexing): cheap to run and to compile. Any split
    gives the same search results; the tree only decides what is skipped."""
    n, m = X.shape
    cap = 2 * n + 1  # a binary tree with nonempty leaves has at most 2N − 1 nodes
    perm = np.empty(n, dtype=np.int64)
    for t in range(n):
        perm[t] = t
    start = np.empty(cap, dtype=np.int64)
    end = np.empty(cap, dtype=np.int64)
    left = np.empty(cap, dtype=np.int64)
    right = np.empty(cap, dtype=np.int64)
    lo = np.empty((cap, m))
    hi = np.empty((cap, m))
    stack = np.empty(cap, dtype=np.int64)
    start[0], end[0] = 0, n
    nodes, top = 1, 1
    stack[0] = 0
    while top > 0:
        top -= 1
        q = stack[top]
        s, e = start[q], end[q]
        left[q] = -1
        right[q] = -1
        for k in range(m):
            lo[q, k] = np.inf
            hi[q, k] = -np.inf
        for t in range(s, e):
            p = perm[t]
            for k in range(m):
                v = X[p, k]
                lo[q, k] = min(lo[q, k], v)
                hi[q, k] = max(hi[q, k], v)
        if e - s <= leaf_size:
            continue
        dim = 0
        for k in range(1, m):
            if hi[q, k] - lo[q, k] > hi[q, dim] - lo[q, dim]:
                dim = k
        if hi[q, dim] == lo[q, dim]:
            continue  # all points coincide: keep as one (large) leaf
        mid = (s + e) // 2
        _select(X, perm, s, e, mid, dim)
        start[nodes], end[nodes] = s, mid
        start[nodes + 1], end[nodes + 1] = mid, e
        stack[top] = nodes
        stack[top + 1] = nodes + 1
        top += 2
        left[q], right[q] = nodes, nodes + 1
        nodes += 2
    return perm, start[:nodes], end[:nodes], left[:nodes], right[:nodes], lo[:nodes], hi[:nodes]


def build_tree(X: np.ndarray) -> KdTree:
    """A k-d tree over X (N, M) for :func:`nearest_outside`."""
    return KdTree(*_build(X, _LEAF_SIZE))


@njit(cache=True, nogil=True)
def _node_bounds(X: np.ndarray, i: int, lo: np.ndarray, hi: np.ndarray, q: int):
    """(lower bound of the nearest, upper bound of the farthest) distance from X_i to node q,
    widened by the relative slack so that rounding can never make them wrong."""
    near = 0.0
    far = 0.0
    for k in range(X.shape[1]):
        x = X[i, k]
        a = lo[q, k] - x
        b = x - hi[q, k]
        gap = max(a, b, 0.0)
        near += gap * gap
        span = max(abs(x - lo[q, k]), abs(hi[q, k] - x))
        far += span * span
    return np.sqrt(near) * (1.0 - _SLACK), np.sqrt(far) * (1.0 + _SLACK) + 1e-300


def _nearest_outside(X: np.ndarray, perm: np.ndarray, start: np.ndarray, end: np.ndarray,
                    left: np.ndarray, right: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    eps: float, L: int, out_idx: np.ndarray, out_d: np.ndarray,
                    found: np.ndarray) -> None:
    """For every agent, its L nearest agents outside β (d > ε; all others when ε = 0).

    Fills out_idx (N, L), out_d (N, L) nearest first (ties by lower index), and found (N,)
    with how many were found: found[i] < L means fewer than L agents lie outside β_i, and
    row i must be answered another way (its farthest agents inside β are needed).
    """
    n = X.shape[0]
    depth = 2 * (int(np.log2(n + 1)) + 4) + 64
    for i in prange(n):
        grp = np.empty(L, dtype=np.int64)
        key = np.empty(L, dtype=np.float64)
        stack = np.empty(depth * 2, dtype=np.int64)
        stack[0] = 0
        top = 1
        count = 0
        while top > 0:
            top -= 1
            q = stack[top]
            near, far = _node_bounds(X, i, lo, hi, q)
            if count == L and near > out_d[i, L - 1]:
                continue  # wholly beyond the current L-th candidate
            if eps > 0.0 and far <= eps:
                continue  # wholly inside β_i: none of these can be chosen
            if left[q] < 0:
                for t in range(start[q], end[q]):
                    j = perm[t]
                    if j == i:
                        continue
                    d = _distance(X, i, j)
                    if eps == 0.0 or d > eps:
                        count = _insert(count, L, 0, d, j, d, grp, key, out_idx[i], out_d[i])
                continue
            # visit the nearer child first (pushed last)
            n_l, _ = _node_bounds(X, i, lo, hi, left[q])
            n_r, _ = _node_bounds(X, i, lo, hi, right[q])
            first, second = (left[q], right[q]) if n_l <= n_r else (right[q], left[q])
            stack[top] = second
            stack[top + 1] = first
            top += 2
        found[i] = count


def _threaded(fn):
    """``fn`` compiled with threads (``prange`` in parallel). It is compiled from a copy
    named ``<name>_threads``: numba's cache keys an entry by the function's qualified name,
    its bytecode and the argument types, not by its options, so both variants of one
    function would share one entry, and whichever was compiled first would be loaded for
    both (the serial code for large swarms, or threads for small ones)."""
    copy = types.FunctionType(fn.__code__, fn.__globals__, f"{fn.__name__}_threads",
                              fn.__defaults__, fn.__closure__)
    copy.__qualname__ = f"{fn.__qualname__}_threads"
    copy.__doc__ = fn.__doc__
    return njit(cache=True, nogil=True, parallel=True)(copy)


_top_serial = njit(cache=True, nogil=True)(_top_priority_all)
_top_parallel = _threaded(_top_priority_all)
_nearest_serial = njit(cache=True, nogil=True)(_nearest_outside)
_nearest_parallel = _threaded(_nearest_outside)


def top_priority_all(X: np.ndarray, rows: np.ndarray, eps: float, L: int,
                     out_idx: np.ndarray, out_d: np.ndarray) -> None:
    """See :func:`_top_priority_all` (threads only for large swarms)."""
    kernel = _top_parallel if rows.shape[0] >= PARALLEL_MIN_AGENTS else _top_serial
    kernel(X, rows, eps, L, out_idx, out_d)


def nearest_outside(X: np.ndarray, tree: KdTree, eps: float, L: int, out_idx: np.ndarray,
                    out_d: np.ndarray, found: np.ndarray) -> None:
    """See :func:`_nearest_outside` (threads only for large swarms)."""
    kernel = _nearest_parallel if X.shape[0] >= PARALLEL_MIN_AGENTS else _nearest_serial
    kernel(X, tree.perm, tree.start, tree.end, tree.left, tree.right, tree.lo, tree.hi,
           eps, L, out_idx, out_d, found)


def compile_all(parallel: bool = True) -> dict[str, float]:
    """Compile (or load from numba's cache) every kernel for the types the guidance passes,
    on a tiny swarm; returns the seconds each took. Run once at set-up
    (``python -m rdv.math.kernels``) so that no run pays the compilation: the cache lives
    beside this file (or in ``NUMBA_CACHE_DIR``) and holds for this machine's CPU."""
    import time

    X = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [5.0, 5.0]])
    n, L = X.shape[0], 2
    rows = np.arange(n, dtype=np.intp)
    took: dict[str, float] = {}

    def timed(name: str, fn, *args) -> None:
        t0 = time.perf_counter()
        fn(*args)
        took[name] = time.perf_counter() - t0

    timed("build_tree", build_tree, X)
    tree = build_tree(X)
    kernels = [("nearest_outside", _nearest_serial), ("top_priority_all", _top_serial)]
    if parallel:
        kernels += [("nearest_outside (threads)", _nearest_parallel),
                    ("top_priority_all (threads)", _top_parallel)]
    for name, kernel in kernels:
        idx = np.empty((n, L), dtype=np.intp)
        d = np.empty((n, L))
        if name.startswith("nearest"):
            timed(name, kernel, X, tree.perm, tree.start, tree.end, tree.left, tree.right,
                  tree.lo, tree.hi, 1.0, L, idx, d, np.zeros(n, dtype=np.intp))
        else:
            timed(name, kernel, X, rows, 1.0, L, idx, d)
    return took


if __name__ == "__main__":
    for _name, _s in compile_all().items():
        print(f"{_name}: {_s:.2f} s")
