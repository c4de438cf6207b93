"""Keeping bodies apart without a planner: each agent limits its own velocity so that it
never closes on a neighbour it hears faster than a barrier allows ("stopping short").

Pure numpy; no I/O. Symbols, with those of the paper (section II):

* X_i (M,)   the agent's own position (its odometry), m; X_j its neighbours' positions
             as heard (their beacons), m. Every neighbour heard counts, not only the L
             priority neighbours that shape Uc_i.
* Uc_i (M,)  the guidance of eq. 4 (priority zone ε, L neighbours), m/s.
* D          the centre distance to keep, m: r_i + r_j + s for body radii r and the gap
             s the scenario asks for (the scenario takes the largest radius for every
             pair, since a beacon does not carry its sender's size).
* γ          the barrier rate, 1/s.

For each neighbour j, with d_j = |X_i − X_j|, the unit vector away from it
n̂_j = (X_i − X_j)/d_j and the margin h_j = d_j − D, the agent's velocity U is *safe* if

    n̂_jᵀ U ≥ −(γ/2)·h_j        for every j                                       (S)

It may close on j at no more than half the rate γ·h_j; j, running the same rule, takes
the other half. If both keep their half, ḣ_j = n̂_jᵀ(U_i − U_j) ≥ −γ·h_j, so
h_j(t) ≥ h_j(0)·e^{−γt}: a pair that starts at least D apart never comes closer than D
(a decentralised control barrier function with the responsibility split equally, as in
Wang, Ames and Egerstedt's safety barrier certificates for multi-robot systems). When
h_j < 0 (a pair already too close, e.g. after a tracking lag) (S) asks the agent to move
apart at (γ/2)·|h_j|.

:func:`keep_separation` returns the safe velocity nearest to Uc_i (least squares). It is
Uc_i itself whenever Uc_i is safe, in particular whenever no neighbour is nearer than
D + 2|Uc_i|/γ: away from contact the paper's protocol, and its proof (Props. 1-2, which
assume Ẋ_i = Uc_i), are untouched. Near contact the projection only removes (part of)
the components of Uc_i that point at near neighbours; what it changes, and why the
swarm then gathers rather than meets at a point, is in :func:`keep_separation`.

Kinds whose velocity is not the guidance apply (S) to their own velocity:
:func:`safe_speeds` for a body that moves only along its heading (a car),
:func:`brake` for a body that tracks Uc through its dynamics (a double integrator).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Clearance", "Separation", "brake", "clearance", "keep_distance_m",
           "keep_separation", "safe_speeds", "swarm_clearances"]

_TOL = 1e-12
_COINCIDENT_M = 1e-9


def keep_distance_m(radii_m: object, gap_m: float) -> float:
    """D = 2·max r + s: the centre distance every agent keeps, from the bodies' radii
    (m) and the gap s (m). One D for every pair, since a beacon does not carry its
    sender's size: the largest body sets it."""
    r = np.asarray(radii_m, dtype=np.float64).reshape(-1)
    return 2.0 * float(r.max(initial=0.0)) + float(gap_m)


@dataclass(frozen=True)
class Separation:
    """What an agent keeps: centre distance D (``keep_m``, m) and barrier rate γ
    (``rate_per_s``, 1/s). A sampled agent acting every T seconds needs γ·T < 1 (each
    period then closes at most half the margin on its side)."""

    keep_m: float
    rate_per_s: float = 2.0

    def __post_init__(self) -> None:
        if not (self.keep_m > 0.0 and math.isfinite(self.keep_m)):
            raise ValueError(f"keep_m (D) must be finite and > 0; got {self.keep_m}")
        if not (self.rate_per_s > 0.0 and math.isfinite(self.rate_per_s)):
            raise ValueError(f"rate_per_s (γ) must be finite and > 0; got {self.rate_per_s}")


@dataclass(frozen=True)
class Clearance:
    """The constraints (S) on one agent's velocity U (M,): U is safe iff
    ``normals @ U ≥ bounds`` row by row. normals (J, M) unit vectors n̂_j away from each
    neighbour, bounds (J,) −(γ/2)·h_j in m/s; J = 0 constrains nothing."""

    normals: np.ndarray
    bounds: np.ndarray

    @property
    def empty(self) -> bool:
        return self.bounds.size == 0

    def slack(self, velocity: np.ndarray) -> np.ndarray:
        """n̂_jᵀU − b_j (J,): ≥ 0 where U is safe with respect to neighbour j."""
        return self.normals @ np.asarray(velocity, dtype=np.float64) - self.bounds


def clearance(own_position: np.ndarray, neighbour_positions: np.ndarray,
              separation: Separation) -> Clearance:
    """The constraints (S) of an agent at X_i (M,) among neighbours heard at (K, M).

    A neighbour at the very same point (d < 1 nm) gives no direction; it is taken to lie
    on the −x side (n̂ = +x), a fixed choice that any agent makes the same way (the
    scenario refuses start poses in contact, so this is a last resort).
    """
    own = np.asarray(own_position, dtype=np.float64)
    nb = np.asarray(neighbour_positions, dtype=np.float64).reshape(-1, own.shape[0])
    diff = own[None, :] - nb
    d = np.sqrt((diff * diff).sum(axis=1))
    far = d > _COINCIDENT_M
    normals = np.zeros_like(diff)
    normals[far] = diff[far] / d[far, None]
    normals[~far, 0] = 1.0
    bounds = -0.5 * separation.rate_per_s * (d - separation.keep_m)
    return Clearance(normals=normals, bounds=bounds)


def keep_separation(uc: np.ndarray, c: Clearance) -> np.ndarray:
    """The safe velocity nearest to the guidance: argmin |U − Uc|² subject to (S), (M,).

    Uc (M,) m/s, ``c`` from :func:`clearance`. The constraint set is a convex polyhedron
    holding U = 0 whenever every h_j ≥ 0, and the projection onto a convex set holding 0
    never lengthens a vector, so |U| ≤ |Uc|: a constraint with −b_j ≥ |Uc| (a neighbour
    farther than D + 2|Uc|/γ) is never active. Solved exactly: the KKT point is found
    among the active sets of at most M constraints (a vertex of the polyhedron in M
    dimensions has M), the smallest first, so the usual cases (none or one active)
    cost one or two tiny solves. If no velocity satisfies (S) (an agent squeezed between
    neighbours it already overlaps), the bounds are relaxed to min(b_j, 0), "close on
    nobody", which U = 0 always satisfies.

    What this does to the paper's protocol. Where no constraint is active, Ẋ_i = Uc_i
    and eqs. 8-20 hold as printed: every agent's nearest priority neighbour outside ε
    comes closer (Prop. 1), the largest distance dx_i shrinks (Prop. 2). Where one is
    active, U_i = Uc_i + Σ λ_j n̂_j with λ_j ≥ 0: the agent gives up only motion towards
    the neighbours within the barrier. Convergence to one point (eq. 11) is then
    impossible by design; what remains is the equilibria of the projected field, where
    every agent's Uc_i lies in the cone of the directions to the neighbours that block
    it (a jammed cluster). Two conditions keep those equilibria compact:

    * **ε > D.** With ε ≤ D an agent's nearest neighbour outside β_i may be one it is
      already held D from; two such agents follow each other, block each other, and
      stand still wherever they are. With ε > D the agents held at D are inside β_i, of
      low priority (eq. 3), and the agent follows the nearest agent *beyond* them.
    * **No aligned jams.** A straight chain in which each agent's target lies exactly
      behind the neighbour that blocks it is an equilibrium, but an unstable one: any
      offset leaves a tangential component of Uc_i, along which the agent slides round
      its neighbour.
    """
    u = np.asarray(uc, dtype=np.float64)
    if c.empty:
        return u.copy()
    A, b = c.normals, c.bounds
    out = _project(u, A, b)
    if out is None:
        out = _project(u, A, np.minimum(b, 0.0))
    assert out is not None          # U = 0 is feasible for the relaxed bounds
    return out


def _project(u: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    scale = max(1.0, float(np.abs(u).max(initial=0.0)), float(np.abs(b).max(initial=0.0)))
    tol = _TOL * scale
    if (A @ u - b >= -tol).all():
        return u.copy()
    # With every b_j ≤ 0 the optimum has |U| ≤ |Uc|, so a constraint with b_j ≤ −|Uc|
    # cannot bind; an overlap (b_j > 0) may ask for more speed than |Uc|: try them all.
    norm = float(np.sqrt(u @ u))
    cand = np.flatnonzero(b > -norm - tol) if (b <= 0.0).all() else np.arange(b.size)
    # One active constraint (the usual case), for every candidate at once: U = Uc + λ·n̂_j
    # with λ = b_j − n̂_jᵀUc (the normals are unit vectors).
    Ac = A[cand]
    lam = b[cand] - Ac @ u
    U1 = u[None, :] + lam[:, None] * Ac
    ok = (lam >= -tol) & ((A @ U1.T - b[:, None]) >= -10.0 * tol).all(axis=0)
    if ok.any():
        return U1[int(np.argmax(ok))]
    m = u.shape[0]
    for size in range(2, min(m, cand.size) + 1):
        S = np.array(list(itertools.combinations(cand.tolist(), size)), dtype=np.intp)
        AS = A[S]                                           # (P, size, M)
        G = AS @ AS.transpose(0, 2, 1)
        ok = np.abs(np.linalg.det(G)) > 1e-12               # dependent rows: a smaller set
        if not ok.any():
            continue
        S, AS, G = S[ok], AS[ok], G[ok]
        lam = np.linalg.solve(G, (b[S] - AS @ u)[..., None])[..., 0]
        U = u[None, :] + np.einsum("psm,ps->pm", AS, lam)
        good = (lam >= -tol).all(axis=1) & ((A @ U.T - b[:, None]) >= -10.0 * tol).all(axis=0)
        if good.any():
            return U[int(np.argmax(good))]
    return None


def safe_speeds(heading: np.ndarray, c: Clearance) -> tuple[float, float]:
    """The speeds v (m/s) at which a body moving along the unit vector ``heading`` (M,)
    satisfies (S): the interval [lo, hi], with lo ≤ 0 ≤ hi whenever every h_j ≥ 0.

    A car can only move along its heading, U = v·ê, so (S) reads v·(n̂_jᵀê) ≥ b_j: a
    lower bound on v from the neighbours behind it, an upper bound from those ahead. A
    neighbour abeam (n̂_jᵀê = 0) bounds nothing the car can do. If the bounds cross (the
    body overlaps neighbours on both sides), they are relaxed to min(b_j, 0) as in
    :func:`keep_separation`, so 0 is always allowed.
    """
    e = np.asarray(heading, dtype=np.float64)
    if c.empty:
        return -math.inf, math.inf
    lo, hi = _interval(c.normals @ e, c.bounds)
    if lo > hi:
        lo, hi = _interval(c.normals @ e, np.minimum(c.bounds, 0.0))
    return lo, hi


def _interval(k: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    ahead, behind = k < -_TOL, k > _TOL
    hi = float((b[ahead] / k[ahead]).min(initial=math.inf))
    lo = float((b[behind] / k[behind]).max(initial=-math.inf))
    return lo, hi


def brake(velocity: np.ndarray, c: Clearance, gain_per_s: float) -> np.ndarray:
    """An acceleration (M,) m/s² that drives the parts of a body's own velocity Ẋ (M,)
    m/s that break (S) back to the barrier: K_s·Σ_j max(0, b_j − n̂_jᵀẊ)·n̂_j.

    For a body that follows Uc through its dynamics (the double integrator of eq. 33
    tracks the projected guidance with a lag): the velocity component towards a near
    neighbour then relaxes to the allowed one at rate K_s (``gain_per_s``, 1/s) instead
    of at the NADF's rate along Uc. Zero while Ẋ is safe.
    """
    v = np.asarray(velocity, dtype=np.float64)
    if c.empty:
        return np.zeros_like(v)
    excess = np.maximum(0.0, -c.slack(v))
    return gain_per_s * (excess @ c.normals)


def swarm_clearances(positions_m: np.ndarray, heard_m: np.ndarray, separation: Separation,
                     reach_m: float = math.inf) -> list[Clearance]:
    """Every agent's constraints (S) at once: agent i at positions (N, M)[i] among the
    others as it hears them, heard (N, M) (possibly delayed), within ``reach_m`` of it
    (m, measured on what it hears). Row i equals :func:`clearance` of its own position
    among the rows of ``heard`` other than i within reach."""
    X = np.asarray(positions_m, dtype=np.float64)
    H = np.asarray(heard_m, dtype=np.float64)
    n = X.shape[0]
    diff = X[:, None, :] - H[None, :, :]
    d = np.sqrt((diff * diff).sum(axis=-1))
    out = []
    idx = np.arange(n)
    for i in range(n):
        keep = (idx != i) & (d[i] <= reach_m)
        out.append(clearance(X[i], H[keep], separation))
    return out
