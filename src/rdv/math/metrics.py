"""Swarm metrics of the paper (section III), as pure functions over numpy arrays.

* d_xm (eq. 22): the largest, over agents, of the distance to the nearest agent outside
  the priority zone:  d_xm = max_i min_{j : d_ij > ε} d_ij. (The paper also writes it
  d_xn; the two name the same quantity.) Agents with nobody outside their ε-ball have no
  term; if no agent has anyone outside, d_xm = 0.
* the swarm diameter max_ij d_ij, from the convex hull (never an N × N matrix);
* Tc (eq. 26): the first time after which every pairwise distance stays ≤ δ, i.e. the
  diameter stays ≤ δ;
* distance travelled by each agent, its mean dL and spread Δ = max − min;
* the meeting point, and its offset from the initial centroid;
* for aircraft, which cannot stop and orbit the meeting point instead: the smallest
  circle enclosing them (horizontal plane), and the orbit criterion "every aircraft
  within R + δ of one common centre" (:func:`orbit_convergence`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdv.math.guidance import check_positions, swarm_guidance

__all__ = [
    "OrbitCheck",
    "TravelStats",
    "convergence_index",
    "diameter",
    "dxm",
    "dxm_from_nearest",
    "enclosing_circle",
    "orbit_convergence",
    "path_lengths",
    "travel_stats",
]

# Pairs handled together by the exact pairwise scans.
_PAIR_BLOCK = 1 << 20
# Up to this many agents d_xm is a plain blocked numpy scan (no compiled kernels, so a
# process watching a small swarm never loads numba).
SMALL_SWARM = 2048


def dxm_from_nearest(nearest_priority_m: np.ndarray, eps_m: float) -> float:
    """d_xm from each agent's distance to its first-priority neighbour (N,).

    The first agent in the priority order (eq. 3) is the nearest one outside ε whenever
    one exists, so the sim can reuse the distances its guidance step already computed.
    """
    d = np.asarray(nearest_priority_m, dtype=np.float64)
    outside = d > eps_m
    return float(d[outside].max()) if outside.any() else 0.0


def dxm(positions: np.ndarray, eps_m: float) -> float:
    """d_xm of eq. 22 for positions (N, M), metres."""
    X = check_positions(positions)
    n = X.shape[0]
    if n < 2:
        return 0.0
    if n > SMALL_SWARM:
        return dxm_from_nearest(swarm_guidance(X, eps_m, 1).distances[:, 0], eps_m)
    best = 0.0
    block = max(1, _PAIR_BLOCK // n)
    for start in range(0, n, block):
        diff = X[start:start + block, None, :] - X[None, :, :]
        d = np.sqrt((diff * diff).sum(axis=-1))
        d[~(d > eps_m)] = np.inf              # self, coincident and inside-β agents
        nearest = d.min(axis=1)
        best = max(best, float(nearest[np.isfinite(nearest)].max(initial=0.0)))
    return best


def diameter(positions: np.ndarray) -> float:
    """The largest pairwise distance of positions (N, M), in metres.

    The farthest pair are vertices of the convex hull, so only hull vertices are compared
    (2-D and 3-D, via Qhull). Degenerate sets (collinear, coplanar, coincident, or N ≤ M + 1)
    and M > 3 fall back to an exact pairwise scan in blocks, which never holds an N × N
    matrix in memory.
    """
    X = check_positions(positions)
    n, m = X.shape
    if n < 2:
        return 0.0
    if m == 1:
        return float(X[:, 0].max() - X[:, 0].min())
    cand = X
    if m <= 3 and n > m + 1:
        from scipy.spatial import ConvexHull, QhullError  # lazily: keeps rdv.agent processes small

        try:
            hull = ConvexHull(X - X.mean(axis=0))
            cand = X[hull.vertices]
        except QhullError:
            cand = X
    return _pairwise_max(cand)


def _pairwise_max(X: np.ndarray) -> float:
    n = X.shape[0]
    block = max(1, _PAIR_BLOCK // n)
    best = 0.0
    for start in range(0, n, block):
        diff = X[start:start + block, None, :] - X[None, :, :]
        best = max(best, float(np.sqrt((diff * diff).sum(axis=-1)).max()))
    return best


def convergence_index(diameters_m: np.ndarray, delta_m: float) -> int | None:
    """Index k of Tc (eq. 26): the first sample after which the diameter stays ≤ δ.

    ``diameters_m`` (T,) is the diameter at samples 0..T−1. Returns None if the last
    sample is above δ (not converged within the record).
    """
    d = np.asarray(diameters_m, dtype=np.float64)
    if d.size == 0 or not d[-1] <= delta_m:
        return None
    above = np.flatnonzero(~(d <= delta_m))
    return 0 if above.size == 0 else int(above[-1]) + 1


def path_lengths(trajectory_m: np.ndarray) -> np.ndarray:
    """Distance travelled by each agent along a trajectory (T, N, M); returns (N,)."""
    traj = np.asarray(trajectory_m, dtype=np.float64)
    if traj.ndim != 3:
        raise ValueError(f"trajectory must have shape (T, N, M); got {traj.shape}")
    if traj.shape[0] < 2:
        return np.zeros(traj.shape[1])
    steps = np.diff(traj, axis=0)
    return np.sqrt((steps * steps).sum(axis=-1)).sum(axis=0)


@dataclass(frozen=True)
class TravelStats:
    """dL (mean distance travelled), Δ (max − min) and the meeting point.

    meeting_point_m is the centroid of the final positions; offset_m its distance from
    the centroid of the initial positions.
    """

    dL_m: float
    Delta_m: float
    meeting_point_m: np.ndarray
    centroid_initial_m: np.ndarray
    offset_m: float


def travel_stats(travelled_m: np.ndarray, initial_m: np.ndarray, final_m: np.ndarray
                 ) -> TravelStats:
    """Summarise per-agent distances travelled (N,) and initial/final positions (N, M)."""
    t = np.asarray(travelled_m, dtype=np.float64)
    c0 = check_positions(initial_m, "initial positions").mean(axis=0)
    c1 = check_positions(final_m, "final positions").mean(axis=0)
    return TravelStats(
        dL_m=float(t.mean()) if t.size else 0.0,
        Delta_m=float(t.max() - t.min()) if t.size else 0.0,
        meeting_point_m=c1,
        centroid_initial_m=c0,
        offset_m=float(np.linalg.norm(c1 - c0)),
    )


# --------------------------------------------------------------------------- orbits


def enclosing_circle(points_m: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest circle enclosing the points (N, 2) m: (centre (2,), radius m).

    Exact for small N (aircraft swarms): the smallest enclosing circle is fixed by two
    points (a diameter) or three (their circumcircle), so every pair and every
    non-degenerate triple is a candidate, and the smallest candidate that holds all
    points (to 1e-9 relative) wins. O(N⁴) work; meant for N up to a few dozen.
    N = 1 gives (the point, 0). Raises ValueError for N = 0 or non-finite input.
    """
    P = check_positions(points_m, "points_m", dim=2)
    n = P.shape[0]
    if n == 0:
        raise ValueError("no points")
    if n == 1:
        return P[0].copy(), 0.0
    scale = max(1.0, float(np.abs(P).max()))
    tol = 1e-9 * scale
    best_c, best_r = None, np.inf

    def consider(c: np.ndarray, r: float) -> None:
        nonlocal best_c, best_r
        if r < best_r and float(np.sqrt(((P - c) ** 2).sum(axis=1)).max()) <= r + tol:
            best_c, best_r = c, r

    for i in range(n):
        for j in range(i + 1, n):
            c = 0.5 * (P[i] + P[j])
            consider(c, float(np.hypot(*(P[i] - c))))
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                a, b, c3 = P[i], P[j], P[k]
                d = 2.0 * ((b[0] - a[0]) * (c3[1] - a[1]) - (b[1] - a[1]) * (c3[0] - a[0]))
                if abs(d) <= 1e-12 * scale * scale:
                    continue              # collinear: a pair already covers it
                ba, ca = b - a, c3 - a
                ux = ((ca[1]) * (ba @ ba) - (ba[1]) * (ca @ ca)) / d
                uy = ((ba[0]) * (ca @ ca) - (ca[0]) * (ba @ ba)) / d
                centre = a + np.array([ux, uy])
                consider(centre, float(np.hypot(ux, uy)))
    assert best_c is not None
    return np.asarray(best_c, dtype=np.float64), float(best_r)


@dataclass(frozen=True)
class OrbitCheck:
    """The orbit criterion for a set of aircraft (see :func:`orbit_convergence`)."""

    converged: bool
    centre_m: tuple[float, float]       # the common centre (horizontal, m)
    spread_m: float                     # the largest aircraft distance from it, m
    limit_m: float                      # R + δ
    distances_m: tuple[float, ...] = ()  # each aircraft's horizontal distance from it, m


def orbit_convergence(positions_m: np.ndarray, radius_m: float, delta_m: float) -> OrbitCheck:
    """Are all aircraft within R + δ of one common centre? positions (N, 2 or 3) m.

    Only the horizontal coordinates count (the altitudes are separated on purpose). The
    centre is that of the smallest enclosing circle: it minimises the largest distance,
    so if any centre satisfies the criterion this one does, and the answer does not
    depend on how the aircraft are spread round the orbit (a centroid would be pulled
    towards where they bunch). converged ⇔ its radius ≤ R + δ.
    """
    P = check_positions(positions_m, "positions_m")
    if P.shape[1] < 2:
        raise ValueError("the orbit criterion needs at least two dimensions")
    if not (radius_m >= 0.0 and delta_m >= 0.0):
        raise ValueError(f"radius_m and delta_m must be ≥ 0; got {radius_m}, {delta_m}")
    centre, spread = enclosing_circle(P[:, :2])
    limit = radius_m + delta_m
    dist = np.sqrt(((P[:, :2] - centre) ** 2).sum(axis=1))
    return OrbitCheck(converged=spread <= limit, centre_m=(float(centre[0]), float(centre[1])),
                      spread_m=spread, limit_m=limit,
                      distances_m=tuple(float(d) for d in dist))
