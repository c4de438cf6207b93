"""When ``rdv up`` stops, and why: the convergence judge (pure: no I/O, no clocks).

``rdv up`` feeds a :class:`Judge` one :class:`View` after each batch of messages: the
world's latest metrics, the sim time, the agents expected and alive, the fixed-wing
agents' latest beacons and the wall time. :meth:`Judge.step` returns the reason the run
is over, or None:

* ``converged``: the diameter ≤ δ held for ``hold`` sim seconds with every expected
  agent present in the world's metrics and none still to join, judged on the bodies of
  the expected agents alone (:func:`judged_ids`: a body that failed, i.e. left the world,
  is not waited for, and a body whose agent's process is gone while someone else holds
  its token is not one of the swarm's) (for bodies with a size:
  *gathered*, :func:`ground_met`, held as long); for fixed-wing agents,
  every scenario aircraft within R + δ of one common centre
  (:func:`rdv.math.metrics.orbit_convergence`), held for ``hold`` in the aircraft's own
  time (their beacons' stamps, which lag the world's clock when a bridge cannot keep
  up), with all of them flying;
* every agent gone: each agent that was ever alive has left (its liveliness token is
  gone: a kill -9 is seen within milliseconds) and none is still to join or to appear;
* the sim clock did not start: it stayed at 0 while no agent joined for ``start_wall_s``
  wall seconds (each join restarts that wait: on a loaded machine agent processes come
  up one after another, and slowly);
* the sim clock stalled: once started, no progress for ``stall_wall_s`` wall seconds;
* ``timeout``: the sim time reached ``timeout_s``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rdv.comms.messages import Beacon, Metrics
from rdv.scenario import Scenario

__all__ = ["CONVERGED", "TIMEOUT", "Judge", "JudgeParams", "View", "gather_check", "ground_met",
           "judge_params", "judged_ids", "orbit_radii"]

CONVERGED = "converged"
TIMEOUT = "timeout"
_TOL = 1e-9


@dataclass(frozen=True)
class JudgeParams:
    """δ (m), hold (sim s), the timeout (sim s), the start and clock-stall limits (wall s); the
    fixed-wing agents' ids and their common loiter radius R (m); for bodies with a size,
    the gathering radius R_g (m; None: the paper's point model, judged by δ) and the
    bodies' radii as (id, m) pairs."""

    delta_m: float
    hold_s: float
    timeout_s: float
    stall_wall_s: float = 60.0
    start_wall_s: float = 60.0
    vehicle_ids: frozenset[int] = frozenset()
    loiter_radius_m: float = 0.0
    gather_radius_m: float | None = None
    body_radii: tuple[tuple[int, float], ...] = ()


def judge_params(scn: Scenario, timeout_s: float, stall_wall_s: float = 60.0,
                 start_wall_s: float = 60.0) -> JudgeParams:
    """The judge's parameters for a scenario: its convergence rule, its aircraft and, for
    bodies with a size, R_g and every body's radius."""
    conv = scn.convergence
    return JudgeParams(delta_m=conv.delta_m, hold_s=conv.hold_s, timeout_s=timeout_s,
                       stall_wall_s=stall_wall_s, start_wall_s=start_wall_s,
                       vehicle_ids=scn.vehicle_ids,
                       loiter_radius_m=scn.loiter_radius_m or 0.0,
                       gather_radius_m=scn.gather_radius_m,
                       body_radii=tuple(scn.radii_m.items()) if scn.sized else ())


@dataclass(frozen=True)
class View:
    """What ``rdv up`` knows at one moment.

    t_s: the sim clock; wall_s: the wall clock (any origin); metrics: the world's latest;
    expected: the agents that must be present (running here, or alive elsewhere);
    pending: whether agents are still to join (here, or elsewhere and not yet seen);
    alive / ever_alive: agents with a liveliness token now / at any time;
    aircraft: the fixed-wing agents' latest beacons.
    """

    t_s: float
    wall_s: float
    metrics: Metrics | None = None
    expected: frozenset[int] = frozenset()
    pending: bool = False
    alive: frozenset[int] = frozenset()
    ever_alive: frozenset[int] = frozenset()
    aircraft: Mapping[int, Beacon] = field(default_factory=dict)


class Judge:
    """The stop decision over a run (see the module docstring)."""

    def __init__(self, p: JudgeParams) -> None:
        self.p = p
        self.below_since: float | None = None       # sim s the diameter went ≤ δ
        self.orbit: Any = None                      # the latest orbit check
        self.orbit_below_since: float | None = None
        self.orbit_t = 0.0                          # the oldest of the aircraft's stamps
        self.orbit_radii_range: tuple[float, float] | None = None   # over the hold
        self.last_t = -1.0
        self.last_t_wall: float | None = None
        self.gone_at: float | None = None           # sim s the last agent left
        self.joined = 0                             # agents ever alive, before the start
        self.joined_wall: float | None = None       # wall s of the latest join (or first view)
        self.judged: tuple[int, ...] | None = None  # the bodies of the latest ground check

    def step(self, v: View) -> str | None:
        """The reason the run is over, or None."""
        p = self.p
        if v.t_s <= 0.0:                              # the world holds the clock at 0
            if self.joined_wall is None or len(v.ever_alive) > self.joined:
                self.joined, self.joined_wall = len(v.ever_alive), v.wall_s
            elif v.wall_s - self.joined_wall > p.start_wall_s:
                return (f"the sim clock did not start: {self.joined} agent(s) joined, and no "
                        f"other for {p.start_wall_s:g} s (wall)")
        elif v.t_s > self.last_t or self.last_t_wall is None:
            self.last_t, self.last_t_wall = v.t_s, v.wall_s
        elif v.wall_s - self.last_t_wall > p.stall_wall_s:
            return f"the sim clock stalled for {p.stall_wall_s:g} s (wall)"
        if v.ever_alive and not v.alive and not v.pending:
            self.gone_at = v.t_s
            return (f"every agent is gone ({len(v.ever_alive)} had been alive; the last left "
                    f"by t = {v.t_s:.2f} s)")
        expected = set(v.expected)
        vehicles = p.vehicle_ids
        if vehicles:
            flying = expected & vehicles      # a dead aircraft is not "converged"
            self._check_orbits(v.aircraft, vehicles if flying == vehicles else set())
            expected -= vehicles
        orbits_ok = not vehicles or (self.orbit_below_since is not None and (
            self.orbit_t - self.orbit_below_since >= p.hold_s - _TOL))
        m = v.metrics
        if m is not None and expected:
            self.judged = judged_ids(m, expected)
        if not expected and vehicles:                 # aircraft only
            if orbits_ok and not v.pending:
                self.below_since = self.orbit_below_since
                return CONVERGED
        elif m is not None and not v.pending and expected and self.judged is not None and \
                ground_met(m, p, self.judged):
            if self.below_since is None:
                self.below_since = m.t
            if m.t - self.below_since >= p.hold_s - _TOL and orbits_ok:
                return CONVERGED
        elif m is not None:
            self.below_since = None
        if v.t_s >= p.timeout_s:
            return TIMEOUT
        return None

    def _check_orbits(self, beacons: Mapping[int, Beacon], expected: set[int]) -> None:
        """The orbit criterion from the fixed-wing agents' latest beacons."""
        from rdv.math.metrics import orbit_convergence

        if not expected or not expected <= set(beacons):
            self.orbit_below_since = None
            return
        bs = [beacons[i] for i in sorted(expected)]
        check = orbit_convergence(np.array([b.position for b in bs]), self.p.loiter_radius_m,
                                  self.p.delta_m)
        self.orbit = check
        t = self.orbit_t = min(b.t for b in bs)
        if not check.converged:
            self.orbit_below_since = None
            return
        radii = orbit_radii(beacons, self.p.loiter_radius_m).get("radii_m", [])
        if self.orbit_below_since is None:
            self.orbit_below_since = t
            self.orbit_radii_range = (min(radii), max(radii)) if radii else None
        elif radii and self.orbit_radii_range is not None:
            lo, hi = self.orbit_radii_range
            self.orbit_radii_range = (min(lo, *radii), max(hi, *radii))


def judged_ids(m: Metrics, expected: set[int] | frozenset[int]) -> tuple[int, ...] | None:
    """The bodies a ground check judges: those of the expected agents whose bodies did not
    fail, ascending; None while one of them is not (yet) in the metrics, or none is left."""
    ids = expected - set(m.failed)
    if not ids or not ids <= set(m.ids):
        return None
    return tuple(sorted(ids))


def _rows(m: Metrics, ids: tuple[int, ...] | None) -> tuple[list[int], np.ndarray]:
    """(ids, positions (n, M)) of ``ids`` in ``m`` (every body for None)."""
    P = np.asarray(m.positions, dtype=np.float64).reshape(len(m.ids), -1)
    if ids is None or list(ids) == list(m.ids):
        return list(m.ids), P
    row = {i: r for r, i in enumerate(m.ids)}
    return list(ids), P[[row[i] for i in ids]]


def ground_met(m: Metrics, p: JudgeParams, ids: tuple[int, ...] | None = None) -> bool:
    """Whether the bodies ``ids`` (None: every body in ``m``) meet the criterion at one
    metrics sample: their diameter ≤ δ (the paper's point model), or for bodies with a
    size *gathered* (:func:`rdv.math.metrics.gathered`: every body within R_g of one
    common centre, no two in contact) with no contact episode begun since the previous
    sample."""
    if p.gather_radius_m is None:
        if ids is None or list(ids) == list(m.ids):
            return m.diameter <= p.delta_m
        from rdv.math.metrics import diameter

        return bool(diameter(_rows(m, ids)[1]) <= p.delta_m)
    return not m.new_contacts and gather_check(m, p, ids).gathered


def gather_check(m: Metrics, p: JudgeParams, ids: tuple[int, ...] | None = None) -> Any:
    """:func:`rdv.math.metrics.gathered` of the bodies ``ids`` in ``m`` (None: all), with
    R_g = p's (0 for the point model)."""
    from rdv.math.metrics import gathered

    radii = dict(p.body_radii)
    which, P = _rows(m, ids)
    return gathered(P, np.array([radii.get(i, 0.0) for i in which]), p.gather_radius_m or 0.0)


def orbit_radii(beacons: Mapping[int, Beacon], loiter_radius_m: float) -> dict[str, Any]:
    """How the aircraft orbit, from their last beacons: each one's orbit centre
    (:func:`rdv.math.control.orbit_centres`), their spread, and each aircraft's distance
    from the mean orbit centre (≈ R when they orbit one point)."""
    from rdv.math.control import orbit_centres

    if not beacons:
        return {}
    bs = [beacons[i] for i in sorted(beacons)]
    P = np.array([b.position for b in bs])
    O = orbit_centres(P, np.array([b.velocity for b in bs]), loiter_radius_m)
    c = O[:, :2].mean(axis=0)
    return {"orbit_centres_spread_m": float(np.ptp(O[:, :2], axis=0).max()),
            "radii_m": [float(r) for r in np.linalg.norm(P[:, :2] - c, axis=1)],
            "altitudes_m": [float(z) for z in P[:, 2]]}
