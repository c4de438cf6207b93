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
def _build(X: np.ndarray, leaf_size: int):
    n, m = X.shape
    cap = 2 * n + 1  # a binary tree with nonempty leaves has at most 2N − 1 nodes
    perm = np.arange(n)
    start = np.empty(cap, dtype=np.int64)
    end = np.empty(cap, dtype=np.int64)
    left = np.full(cap, -1, dtype=np.int64)
    right = np.full(cap, -1, dtype=np.int64)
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
        seg = perm[s:e].copy()
        perm[s:e] = seg[np.argsort(X[seg, dim], kind="mergesort")]
        mid = (s + e) // 2
        for child, cs, ce in ((nodes, s, mid), (nodes + 1, mid, e)):
            start[child], end[child] = cs, ce
            stack[top] = child
            top += 1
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


_top_serial = njit(cache=True, nogil=True)(_top_priority_all)
_top_parallel = njit(cache=True, nogil=True, parallel=True)(_top_priority_all)
_nearest_serial = njit(cache=True, nogil=True)(_nearest_outside)
_nearest_parallel = njit(cache=True, nogil=True, parallel=True)(_nearest_outside)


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
