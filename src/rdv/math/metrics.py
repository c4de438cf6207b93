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
  within R + δ of one common centre" (:func:`orbit_convergence`);
* for bodies with a size: contacts (two bodies closer than the sum of their radii) and
  the smallest gap (:func:`contacts`), and the "gathered" criterion, every body within a
  gathering radius of one common centre with no contact (:func:`gathered`; the default
  radius from N and the separation, :func:`gathering_radius_m`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdv.math.guidance import check_positions, swarm_guidance

__all__ = [
    "GATHER_DENSITY",
    "Contacts",
    "GatherCheck",
    "OrbitCheck",
    "TravelStats",
    "contacts",
    "convergence_index",
    "diameter",
    "dxm",
    "dxm_from_nearest",
    "enclosing_circle",
    "enclosing_radius_m",
    "gathered",
    "gathering_radius_m",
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

    Welzl's incremental construction: the circle is fixed by two points (a diameter) or
    three (their circumcircle); each point outside the circle so far must lie on the
    new one, which is rebuilt from it and the points before it. The points are visited
    in a fixed pseudo-random order (default_rng(0)), which makes the expected work
    O(N) and the answer repeatable. "Outside" allows 1e-9 relative slack.
    N = 1 gives (the point, 0). Raises ValueError for N = 0 or non-finite input.
    """
    P = check_positions(points_m, "points_m", dim=2)
    n = P.shape[0]
    if n == 0:
        raise ValueError("no points")
    if n == 1:
        return P[0].copy(), 0.0
    tol = 1e-9 * max(1.0, float(np.abs(P).max()))
    Q = P[np.random.default_rng(0).permutation(n)]

    def first_outside(stop: int, c: np.ndarray, r: float, start: int = 0) -> int | None:
        """The first index in [start, stop) whose point lies outside the circle."""
        d = Q[start:stop] - c
        out = np.flatnonzero(np.sqrt((d * d).sum(axis=1)) > r + tol)
        return None if out.size == 0 else start + int(out[0])

    c, r = Q[0].copy(), 0.0
    i = first_outside(n, c, r, 1)
    while i is not None:                       # Q[i] lies on the circle of Q[:i + 1]
        c, r = Q[i].copy(), 0.0
        j = first_outside(i, c, r)
        while j is not None:                   # ... and Q[j] on that of Q[:j + 1] ∪ {Q[i]}
            c = 0.5 * (Q[i] + Q[j])
            r = float(np.hypot(*(Q[i] - c)))
            k = first_outside(j, c, r)
            while k is not None:               # three points fix the circle
                c, r = _circle_through(Q[i], Q[j], Q[k])
                k = first_outside(j, c, r, k + 1)
            j = first_outside(i, c, r, j + 1)
        i = first_outside(n, c, r, i + 1)
    return np.asarray(c, dtype=np.float64), float(r)


def _circle_through(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    """The circumcircle of a triangle; for (nearly) collinear points, the circle on the
    farthest pair as diameter (which then holds the third)."""
    ba, ca = b - a, c - a
    d = 2.0 * (ba[0] * ca[1] - ba[1] * ca[0])
    scale = max(1.0, float(np.abs(np.stack([a, b, c])).max()))
    if abs(d) <= 1e-12 * scale * scale:
        pairs = ((a, b), (a, c), (b, c))
        p, q = max(pairs, key=lambda pq: float(np.hypot(*(pq[0] - pq[1]))))
        centre = 0.5 * (p + q)
        return centre, float(np.hypot(*(p - centre)))
    ux = (ca[1] * (ba @ ba) - ba[1] * (ca @ ca)) / d
    uy = (ba[0] * (ca @ ca) - ca[0] * (ba @ ba)) / d
    return a + np.array([ux, uy]), float(np.hypot(ux, uy))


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


# --------------------------------------------------------------------------- bodies with a size

# A cluster no looser than this packing density counts as gathered (see gathering_radius_m).
GATHER_DENSITY = 0.5
# Up to this many bodies contacts are found by comparing every pair; beyond, by a k-d tree.
_DENSE_CONTACTS = 64


@dataclass(frozen=True)
class Contacts:
    """Bodies closer than the sum of their radii.

    pairs: (i, j) row indices, i < j, of the bodies in contact (gap < 0), ascending;
    gaps: their gaps d_ij − r_i − r_j (m, < 0); min_gap_m: the smallest gap of any pair
    (m; +inf for fewer than two bodies); min_pair: the pair that has it (None then).
    """

    pairs: tuple[tuple[int, int], ...]
    gaps: tuple[float, ...]
    min_gap_m: float
    min_pair: tuple[int, int] | None


def contacts(positions_m: np.ndarray, radii_m: np.ndarray) -> Contacts:
    """The contacts among bodies at positions (N, M) m with radii (N,) m ≥ 0.

    Two bodies are in contact when d_ij < r_i + r_j (touching exactly is not a contact).
    Every pair is compared up to 64 bodies; beyond, a k-d tree proposes the pairs within
    twice the largest radius (and the nearest pair, for the smallest gap).
    """
    X = check_positions(positions_m)
    r = np.asarray(radii_m, dtype=np.float64).reshape(-1)
    n = X.shape[0]
    if r.shape[0] != n or not np.isfinite(r).all() or (r < 0.0).any():
        raise ValueError(f"radii_m must be (N,) = ({n},) finite values ≥ 0; got {r.shape}")
    if n < 2:
        return Contacts((), (), math.inf, None)
    if n <= _DENSE_CONTACTS:
        i, j = np.triu_indices(n, 1)
    else:
        from scipy.spatial import cKDTree  # lazily: only the world and the tools need it

        tree = cKDTree(X)
        near = tree.query_pairs(max(2.0 * float(r.max()), 0.0), output_type="ndarray")
        _, nn = tree.query(X, k=2)
        extra = np.sort(np.stack([np.arange(n), nn[:, 1]], axis=1), axis=1)
        both = np.unique(np.concatenate([near.reshape(-1, 2), extra]), axis=0)
        i, j = both[:, 0], both[:, 1]
    diff = X[i] - X[j]
    gap = np.sqrt((diff * diff).sum(axis=1)) - r[i] - r[j]
    k = int(np.argmin(gap))
    hit = np.flatnonzero(gap < 0.0)
    order = hit[np.lexsort((j[hit], i[hit]))]
    return Contacts(pairs=tuple((int(i[q]), int(j[q])) for q in order),
                    gaps=tuple(float(gap[q]) for q in order), min_gap_m=float(gap[k]),
                    min_pair=(int(i[k]), int(j[k])))


def gathering_radius_m(n_bodies: int, keep_m: float, density: float = GATHER_DENSITY
                       ) -> float:
    """The default gathering radius R_g of N bodies kept D = ``keep_m`` apart (centre to
    centre), metres: R_g = (D/2)·√(N/η) with η = ``density`` (1/2 by default).

    Why. Discs of radius D/2 about the agents' centres do not overlap. If every centre is
    within R of one point, those discs lie within R + D/2 of it, and N discs fill a
    fraction η of that disc: N·(D/2)² = η·(R + D/2)², so R = (D/2)(√(N/η) − 1). The best
    packing of discs in the plane is hexagonal, η = π/(2√3) ≈ 0.907, and discs jammed at
    random reach about 0.82-0.84; a swarm that stops short of its neighbours, with no
    plan of the cluster, packs looser, and small clusters lose much to their boundary.
    R_g asks for no looser than η = 1/2 and adds D/2 of slack, so that a pair (which
    cannot be closer than D: R ≥ D/2) or a loose ring counts:

        N   R_g / D   best packing's centres within (/ D)
        2   1.00      0.50
        5   1.58      0.85
        20  3.16      2.06
        100 7.07      ≈ 4.9
    """
    if n_bodies < 1:
        raise ValueError(f"n_bodies must be ≥ 1; got {n_bodies}")
    if not (keep_m >= 0.0 and math.isfinite(keep_m)):
        raise ValueError(f"keep_m must be finite and ≥ 0; got {keep_m}")
    if not 0.0 < density <= 1.0:
        raise ValueError(f"density must be in (0, 1]; got {density}")
    return 0.5 * keep_m * math.sqrt(n_bodies / density)


def enclosing_radius_m(positions_m: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (M,), radius m) of the smallest circle (M = 2) or interval (M = 1) holding
    positions (N, M); M = 3 is refused (the ground is a plane)."""
    X = check_positions(positions_m)
    if X.shape[1] == 1:
        lo, hi = float(X[:, 0].min()), float(X[:, 0].max())
        return np.array([0.5 * (lo + hi)]), 0.5 * (hi - lo)
    if X.shape[1] != 2:
        raise ValueError(f"gathering is judged in the plane (M ≤ 2); got M = {X.shape[1]}")
    return enclosing_circle(X)


@dataclass(frozen=True)
class GatherCheck:
    """The "gathered" criterion (see :func:`gathered`)."""

    gathered: bool
    radius_m: float                  # the smallest enclosing circle's radius, m
    limit_m: float                   # R_g, m
    centre_m: tuple[float, ...]      # its centre, m
    contacts: Contacts


def gathered(positions_m: np.ndarray, radii_m: np.ndarray, gather_radius_m: float
             ) -> GatherCheck:
    """Is every body within R_g of one common centre, with no two in contact?

    positions (N, M ≤ 2) m, radii (N,) m. The centre is that of the smallest enclosing
    circle (it minimises the largest distance, so if any centre satisfies the criterion
    this one does); contacts by :func:`contacts`.
    """
    if not (gather_radius_m >= 0.0 and math.isfinite(gather_radius_m)):
        raise ValueError(f"gather_radius_m must be finite and ≥ 0; got {gather_radius_m}")
    X = check_positions(positions_m)
    touching = contacts(X, radii_m)
    if X.shape[0] == 0:
        return GatherCheck(True, 0.0, gather_radius_m, (), touching)
    centre, radius = enclosing_radius_m(X)
    return GatherCheck(gathered=radius <= gather_radius_m and not touching.pairs,
                       radius_m=radius, limit_m=gather_radius_m,
                       centre_m=tuple(float(c) for c in centre), contacts=touching)
