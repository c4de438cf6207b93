"""What ``rdv up`` heard during a run, and the summary it prints (and writes as JSON).

:class:`RunState` is what the launcher's event pump keeps (the newest valid message of
each kind and each agent, liveliness, the ground truth of the bodies); :func:`summary`
turns it, the :class:`rdv.deploy.judge.Judge`'s verdict and the refusals counted on the
way into one JSON-able dict, including the test that the meeting point lies in the
convex hull of the initial positions (:func:`in_convex_hull`, a linear programme), and
the aircraft's own measures and degradations (:mod:`rdv.deploy.aircraft`), and
:func:`human` into the lines printed at the end.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linprog  # imported up front: at teardown it cost ~1.6 s under load

from rdv.comms.messages import AgentStatus, Beacon, Clock, Metrics
from rdv.comms.receive import Rejections
from rdv.comms.voices import ConflictLog
from rdv.deploy.aircraft import AircraftTracker, DegradationThresholds
from rdv.deploy.judge import CONVERGED, Judge, gather_check, orbit_radii
from rdv.math.metrics import diameter
from rdv.scenario import Scenario

__all__ = ["RunState", "human", "in_convex_hull", "summary", "totals"]


@dataclass
class RunState:
    """What the launcher has heard: the newest valid metrics, clock and status of each
    agent, who is alive, each body's travelled distance and position (from the metrics),
    the fixed-wing agents' latest beacons and their measures (``aircraft``). ``frozen``:
    after the stop decision the metrics, clock and liveliness stay as they were (the
    summary is of that moment)."""

    metrics: Metrics | None = None
    clock: Clock | None = None
    statuses: dict[int, AgentStatus] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    ever_alive: set[int] = field(default_factory=set)
    world_up: bool = False
    travelled: dict[int, float] = field(default_factory=dict)
    positions: dict[int, tuple[float, ...]] = field(default_factory=dict)
    beacons: dict[int, Beacon] = field(default_factory=dict)
    frozen: bool = False
    clock_started_wall: float | None = None    # when the sim clock first moved
    stopped_wall: float | None = None
    aircraft: AircraftTracker | None = None
    contact_events: list[tuple[float, int, int]] = field(default_factory=list)  # (t, i, j)
    voices: ConflictLog = field(default_factory=ConflictLog)   # who spoke with two voices
    bounded_since: dict[int, float] = field(default_factory=dict)  # body -> first metrics t
    failed_since: dict[int, float] = field(default_factory=dict)   # ... that said so

    def note_bounds(self, m: Metrics) -> None:
        """Remember when the world first listed each body as bounded or failed."""
        for ids, since in ((m.bounded, self.bounded_since), (m.failed, self.failed_since)):
            for i in ids:
                since.setdefault(i, m.t)

    @property
    def t(self) -> float:
        return self.clock.t if self.clock is not None else 0.0


def totals(statuses: Mapping[int, AgentStatus]) -> dict[str, int]:
    """The agents' beacon counters, summed."""
    tot = {"sent": 0, "received": 0, "dropped": 0, "rejected": 0, "missed_beacons": 0,
           "missed_odometry": 0}
    for s in statuses.values():
        tot["sent"] += s.sent
        tot["received"] += s.received
        tot["dropped"] += s.dropped
        tot["rejected"] += s.rejected
        tot["missed_beacons"] += s.missed_beacons
        tot["missed_odometry"] += s.missed_odometry
    return tot


def in_convex_hull(point: np.ndarray, points: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``point`` (M,) lies in the convex hull of ``points`` (N, M) (within tol)."""
    P = np.asarray(points, dtype=np.float64)
    x = np.asarray(point, dtype=np.float64)
    n = P.shape[0]
    if n == 0:
        return False
    # Feasibility: λ ≥ 0, Σλ = 1, Pᵀλ = x  (works in any dimension, degenerate sets too).
    A_eq = np.vstack([P.T, np.ones((1, n))])
    b_eq = np.concatenate([x, [1.0]])
    res = linprog(np.zeros(n), A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * n, method="highs")
    if res.status == 0:
        return True
    # Allow points within tol of the hull (numerical slack on the boundary).
    dist = np.min(np.linalg.norm(P - x, axis=1))
    return bool(dist <= tol)


def _refusals(counts: Any) -> dict[str, Any]:
    """A Rejections counter (or the counts of one, from a message) as JSON."""
    if isinstance(counts, Rejections):
        return {"total": counts.total, "by_reason": dict(counts.by_reason),
                "by_source": dict(counts.by_source)}
    return {"total": counts.total, "by_reason": counts.reasons(),
            "by_source": counts.sources()}


def _agents(scn: Scenario, st: RunState, flown: Mapping[str, Any],
            exit_codes: Mapping[int, int | None]) -> dict[str, Any]:
    """Each agent's entry of the summary (``flown``: the aircraft's own measures)."""
    m = st.metrics
    final_ids = list(m.ids) if m is not None else []
    agents: dict[str, Any] = {}
    for a in scn.agents:
        i = a.agent_id
        s = st.statuses.get(i)
        own = flown.get(str(i))        # an aircraft: its measures are its beacons'
        agents[str(i)] = {
            "present_at_end": (i in final_ids if own is None
                               else own["final_position"] is not None),
            "travelled_m": st.travelled.get(i) if own is None else own["travelled_m"],
            "initial_position": list(a.pose.position),
            "final_position": (list(st.positions[i]) if i in st.positions else None)
            if own is None else own["final_position"],
            "sent": s.sent if s else 0,
            "received": s.received if s else 0,
            "dropped": s.dropped if s else 0,
            "dropped_loss": s.dropped_loss if s else 0,
            "dropped_range": s.dropped_range if s else 0,
            "rejected": s.rejected if s else 0,
            "rejected_by_reason": s.rejections.reasons() if s else {},
            "missed_beacons": s.missed_beacons if s else 0,
            "missed_odometry": s.missed_odometry if s else 0,
            "final_status": bool(s.final) if s else False,
            "exit_code": exit_codes.get(i),
        }
    return agents


def summary(scn: Scenario, swarm: str, speed: float, st: RunState, judge: Judge, reason: str,
            wall_s: float, exit_codes: Mapping[int, int | None], refused: Rejections,
            degraded: DegradationThresholds | None = None,
            router_refused: Mapping[str, int] | None = None) -> dict[str, Any]:
    """The run as one JSON-able dict (the ``--json`` file). ``router_refused``: the TLS
    handshakes the hub router refused, by reason (:class:`rdv.deploy.router.TlsRefusals`;
    None when the run had no hub router of its own, or no TLS)."""
    m = st.metrics
    converged = reason == CONVERGED
    air = (st.aircraft.summary(degraded or DegradationThresholds())
           if st.aircraft is not None else None)
    agents = _agents(scn, st, air["aircraft"] if air is not None else {}, exit_codes)
    meeting = None
    in_hull = None
    judged = judge.judged if m is not None and judge.judged is not None else None
    if m is not None and m.positions:
        # The swarm's own bodies, as the judge saw them (not a failed one, nor one whose
        # agent's process is gone while someone else holds its token).
        ids = list(m.ids) if judged is None else list(judged)
        row = {i: r for r, i in enumerate(m.ids)}
        P = np.asarray([m.positions[row[i]] for i in ids])
        meeting = P.mean(axis=0).tolist()
        took_part = [a for a in scn.agents if a.agent_id in st.travelled]
        init = np.asarray([a.pose.position for a in took_part]) if took_part else P
        in_hull = in_convex_hull(np.asarray(meeting), init, tol=1e-6)
    tot = totals(st.statuses)
    orbit = judge.orbit
    radius = scn.loiter_radius_m or 0.0
    return {
        "scenario": scn.name,
        "source": scn.source,
        "swarm": swarm,
        "converged": converged,
        "reason": reason,
        "time_s": st.t,
        "Tc_s": judge.below_since if converged else None,
        "wall_s": wall_s,
        "run_wall_s": (st.stopped_wall - st.clock_started_wall
                       if st.stopped_wall is not None and st.clock_started_wall is not None
                       else None),
        "speed": speed,
        "delta_m": scn.convergence.delta_m,
        "hold_s": scn.convergence.hold_s,
        "alive": (m.alive if m is not None else 0) + (air["flying"] if air else 0),
        "diameter_m": None if m is None else (m.diameter if judged is None or
                                              list(judged) == list(m.ids) else
                                              float(diameter(np.asarray(P)))),
        "judged_ids": None if judged is None else list(judged),
        "dxm_m": m.dxm if m is not None else None,
        "meeting_point": meeting,
        "meeting_point_in_initial_hull": in_hull,
        "orbit": None if orbit is None else {
            "converged": bool(orbit.converged), "centre_m": list(orbit.centre_m),
            "spread_m": orbit.spread_m, "limit_m": orbit.limit_m,
            "distances_m": list(orbit.distances_m),
            "loiter_radius_m": scn.loiter_radius_m,
            "ids": sorted(st.beacons), **orbit_radii(st.beacons, radius),
            "radii_range_in_hold_m": (None if judge.orbit_radii_range is None
                                      else list(judge.orbit_radii_range))},
        "gathered": _gathered(scn, st, judge),
        "agents": agents,
        "aircraft": air,
        "degraded": air["degraded"] if air is not None else [],
        "warnings": list(scn.warnings),      # what the scenario may not carry, said at start
        "totals": {**tot, "loss_fraction": (tot["dropped"] / tot["received"]
                                            if tot["received"] else 0.0)},
        "rejected_messages": _refusals(refused),
        "world_rejected": None if m is None else _refusals(m.rejected),
        "router_refused": None if router_refused is None else {
            "total": sum(router_refused.values()), "by_reason": dict(router_refused)},
        "bodies": _bodies(scn, st),
        "conflicted": st.voices.to_json(),
    }


def _bodies(scn: Scenario, st: RunState) -> dict[str, Any]:
    """What the world's physics bounds did: the bodies held to the speed bound, the bodies
    that failed (left the world), each with when ``rdv up`` first heard of it, and what
    the world could not publish."""
    m = st.metrics
    return {"max_body_speed_mps": scn.world.max_body_speed_mps,
            "extent_m": scn.world.extent_m,
            "bounded": {str(i): t for i, t in sorted(st.bounded_since.items())},
            "failed": {str(i): t for i, t in sorted(st.failed_since.items())},
            "world_unsent": 0 if m is None else m.unsent}


def _gathered(scn: Scenario, st: RunState, judge: Judge) -> dict[str, Any] | None:
    """For bodies with a size: the gathering criterion at the end, the gaps, and every
    contact episode the world reported (sim time of the metrics that carried it, ids)."""
    m = st.metrics
    if not scn.sized or m is None:
        return None
    check = gather_check(m, judge.p, judge.judged) if m.ids else None
    return {"radius_m": None if check is None else check.radius_m,
            "limit_m": scn.gather_radius_m, "keep_m": scn.keep_m,
            "gap_m": scn.separation.gap_m if scn.separation is not None else None,
            "centre_m": None if check is None else list(check.centre_m),
            "final_gap_m": m.gap, "min_gap_m": m.min_gap, "contacts": m.contacts,
            "contact_events": [{"t_s": t, "ids": [i, j]} for t, i, j in st.contact_events]}


def _reasons(counts: Mapping[str, int]) -> str:
    return ", ".join(f"{k} {n}" for k, n in sorted(counts.items()))


def _refusal_lines(s: dict[str, Any]) -> list[str]:
    """What the agents, the world, the router and rdv up refused, and who spoke with two
    voices (the summary's lines)."""
    lines: list[str] = []
    by_reason: dict[str, int] = {}
    for a in s["agents"].values():
        for k, n in a["rejected_by_reason"].items():
            by_reason[k] = by_reason.get(k, 0) + n
    if by_reason:
        lines.append(f"  the agents refused: {_reasons(by_reason)}")
    world = s.get("world_rejected")
    if world and world["total"]:
        lines.append(f"  the world refused: {_reasons(world['by_reason'])}")
    router = s.get("router_refused")
    if router and router["total"]:
        lines.append(f"  the router refused {router['total']} TLS handshake(s): "
                     f"{_reasons(router['by_reason'])} (no session was opened)")
    for c in s.get("conflicted", ()):
        until = "the end" if c["now"] else f"t = {c['last_t_s']:.2f} s"
        lines.append(f"  two voices: agent {c['id']} from t = {c['first_t_s']:.2f} s to "
                     f"{until} ({c['why']}): its neighbours ignored it meanwhile")
    own = s["rejected_messages"]
    if own["total"]:
        lines.append(f"  rdv up refused: {_reasons(own['by_reason'])} (malformed, another "
                     "build's message version, not from the key's owner, stamped ahead, ...)")
    return lines


def _body_lines(bodies: dict[str, Any]) -> list[str]:
    """What the world's physics bounds did (the summary's lines)."""
    lines: list[str] = []
    for i, t in (bodies.get("bounded") or {}).items():
        lines.append(f"  body {i} was commanded faster than the world's speed bound "
                     f"({bodies['max_body_speed_mps']:g} m/s) and held to it (from t = {t:.2f} s)")
    for i, t in (bodies.get("failed") or {}).items():
        lines.append(f"  body {i} FAILED by t = {t:.2f} s: it left the world (extent "
                     f"{bodies['extent_m']:g} m); removed, not waited for")
    if bodies.get("world_unsent"):
        lines.append(f"  the world could not publish {bodies['world_unsent']} message(s) "
                     "(dropped and counted; see its log)")
    return lines


def human(s: dict[str, Any]) -> str:
    """The summary's lines, as ``rdv up`` prints them."""
    tc = f", Tc = {s['Tc_s']:.2f} s" if s["Tc_s"] is not None else ""
    mp = s["meeting_point"]
    mp_text = "-" if mp is None else "[" + ", ".join(f"{x:.3f}" for x in mp) + "]"
    tot = s["totals"]
    dm = s["diameter_m"]
    degraded = s.get("degraded") or []
    # Bodies with a size gather (every one within R_g of one centre, no contact); points
    # and aircraft converge.
    met = "GATHERED" if s.get("gathered") else "CONVERGED"
    verdict = met if s["converged"] else f"NOT {met}"
    if degraded:
        verdict += " but DEGRADED"
    air = s.get("aircraft")
    aircraft_only = air is not None and air["flying"] == s["alive"]
    delta_text = "" if s.get("gathered") else f" (δ = {s['delta_m']:g})"
    why = "" if s["converged"] else f" ({s['reason']})"      # converged says why itself
    lines = [
        f"rdv up: {verdict}{why} at t = {s['time_s']:.2f} s sim{tc}, {s['wall_s']:.1f} s wall",
        *[f"  degraded: {why}" for why in degraded],
        *([] if aircraft_only else [
            f"  {s['alive']} agents, diameter {'-' if dm is None else f'{dm:.4f}'} m"
            f"{delta_text}, meeting point {mp_text}"
            + ("" if s["meeting_point_in_initial_hull"] is None else
               f" ({'inside' if s['meeting_point_in_initial_hull'] else 'OUTSIDE'} the "
               "initial hull)")]),
        f"  beacons sent {tot['sent']}, received {tot['received']}, dropped {tot['dropped']} "
        f"({100 * tot['loss_fraction']:.1f} %), rejected {tot['rejected']}",
    ]
    lines += _refusal_lines(s)
    if tot["missed_beacons"]:
        heard = tot["received"] + tot["missed_beacons"]
        lines.append(f"  beacons missed on the way (network, Zenoh, receive ring; summed "
                     f"over receivers): {tot['missed_beacons']} "
                     f"({100 * tot['missed_beacons'] / heard:.2f} %)")
    lines += _body_lines(s.get("bodies") or {})
    if tot["missed_odometry"]:
        lines.append(f"  odometry missed by the agents: {tot['missed_odometry']} (lost on the way, "
                     "or replaced before their process got to it)")
    g = s.get("gathered")
    if g is not None:
        radius = "-" if g["radius_m"] is None else f"{g['radius_m']:.3f}"
        gaps = ("-" if g["min_gap_m"] is None else
                f"{g['final_gap_m']:.3f} m at the end, {g['min_gap_m']:.3f} m at least")
        lines.append(f"  gathered within {radius} m of one centre (R_g = {g['limit_m']:.3f} m, "
                     f"agents keep D = {g['keep_m']:.3f} m); smallest gap {gaps}; "
                     f"{g['contacts']} contact episode(s)")
        for ev in g["contact_events"][:10]:
            lines.append(f"    contact at t = {ev['t_s']:.2f} s: agents {ev['ids'][0]} and "
                         f"{ev['ids'][1]}")
    orbit = s.get("orbit")
    if orbit is not None:
        lines.append(f"  aircraft {orbit['ids']}: all within {orbit['spread_m']:.0f} m of "
                     f"[{orbit['centre_m'][0]:.0f}, {orbit['centre_m'][1]:.0f}] (limit R + δ "
                     f"= {orbit['limit_m']:.0f} m, R = {orbit['loiter_radius_m']:.0f} m); "
                     "distances " + ", ".join(f"{d:.0f}" for d in orbit["distances_m"]) + " m")
    if air is not None:
        for i, a in sorted(air["aircraft"].items(), key=lambda kv: int(kv[0])):
            rate = a["command_rate_hz"]
            lag, p95 = a["max_bridge_lag_s"], a["lag_p95_s"]
            bridge = a["bridge"] or {}
            lines.append(
                f"  aircraft {i}: {a['interface'] or '-'} in {a['mode'] or '-'}, "
                f"{a['commands_sent']} commands ({'-' if rate is None else f'{rate:.2f}'} Hz of "
                f"{a['expected_rate_hz'] or 0:g}), {a['refused']} refused, "
                f"{a['failsafe_entries']} failsafe entries, lag p95 "
                f"{'-' if p95 is None else f'{p95:.1f}'} s (max "
                f"{'-' if lag is None else f'{lag:.1f}'} s), "
                f"{bridge.get('ignored_total', '-')} ignored by the autopilot, "
                f"{'signed' if bridge.get('signed') else 'UNSIGNED'} link")
    travelled = [a["travelled_m"] for a in s["agents"].values() if a["travelled_m"] is not None]
    if travelled:
        lines.append(f"  distance travelled: mean {np.mean(travelled):.2f} m, min "
                     f"{min(travelled):.2f}, max {max(travelled):.2f}")
    lines += [f"  warning: {text}" for text in s.get("warnings", ())]
    return "\n".join(lines)
