"""What an aircraft run measures, and when it was degraded: used by ``rdv up``.

Aircraft (scenario kind ``fixed_wing``) have no body in the world, so the world's metrics
(alive bodies, diameter, distance travelled) say nothing about them. Their measures come
from what they publish and what their bridges record:

* from their beacons: the orbit centres' spread and each aircraft's distance to the
  common orbit centre (:func:`rdv.math.metrics.orbit_convergence`), the path flown, and
  the **lag**: how far the aircraft's own (vehicle) time, as its latest beacon carries it,
  is behind the world's clock; it grows when a bridge cannot keep up with the speed, or
  its agent cannot keep up with its telemetry (a starved CPU: both);
* from their :class:`rdv.comms.messages.VehicleStatus`: the command rate against the rate
  asked, commands the vehicle refused, failsafe entries, link silences;
* from each bridge's ``--stats-json`` at the end: messages and fields the autopilot
  ignored, its own failsafe entries and real-time factor.

A run is **degraded** when any of these passes its threshold
(:class:`DegradationThresholds`, :func:`degradations`); ``rdv up`` says so next to
CONVERGED / NOT CONVERGED, and lists why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rdv.comms.messages import Beacon, VehicleStatus

__all__ = ["AircraftMeasures", "AircraftTracker", "DegradationThresholds", "degradations"]


@dataclass(frozen=True)
class DegradationThresholds:
    """Past these a run is degraded.

    min_command_fraction  the command rate (per second of vehicle time in GUIDED) below
                          this share of the rate the agent asks of itself.
    max_bridge_lag_s      an aircraft's time behind the world's clock above this (sim
                          seconds) for more than 5 % of the run (its 95th percentile over
                          the world's clock ticks): sustained, not one hiccup of a loaded
                          machine, which at 8× real time is 8 sim seconds per wall second.
    max_failsafe_entries, max_refused, max_silences, max_ignored  counts above these.
    """

    min_command_fraction: float = 0.8
    max_bridge_lag_s: float = 2.0
    max_failsafe_entries: int = 0
    max_refused: int = 0
    max_silences: int = 0
    max_ignored: int = 0


@dataclass(frozen=True)
class AircraftMeasures:
    """One aircraft's measures over a run (None: never reported)."""

    agent_id: int
    command_rate_hz: float | None = None
    expected_rate_hz: float | None = None
    refused: int = 0
    failsafe_entries: int = 0
    silences: int = 0
    max_bridge_lag_s: float | None = None
    ignored: int | None = None          # from the bridge's stats (None: no stats)
    lag_p95_s: float | None = None      # the 95th percentile of the lag over the run


def degradations(measures: list[AircraftMeasures],
                 th: DegradationThresholds = DegradationThresholds()) -> list[str]:
    """Why the run was degraded, one short phrase per measure that passed its threshold
    (the worst aircraft named); empty if it was not."""
    out: list[str] = []
    rates = [(m.command_rate_hz / m.expected_rate_hz, m.agent_id) for m in measures
             if m.command_rate_hz is not None and m.expected_rate_hz]
    if rates:
        worst, i = min(rates)
        if worst < th.min_command_fraction:
            out.append(f"commands at {100 * worst:.0f} % of their rate (aircraft {i})")
    missing = [m.agent_id for m in measures if m.command_rate_hz is None]
    if missing:
        out.append(f"no vehicle status from aircraft {missing}")
    lags = [(m.lag_p95_s, m.agent_id) for m in measures if m.lag_p95_s is not None]
    if lags:
        worst_lag, i = max(lags)
        if worst_lag > th.max_bridge_lag_s:
            out.append(f"aircraft {worst_lag:.1f} s behind the world's clock for 5 % of the "
                       f"run (aircraft {i})")
    for name, limit, what in (("failsafe_entries", th.max_failsafe_entries, "failsafe entries"),
                              ("refused", th.max_refused, "commands refused"),
                              ("silences", th.max_silences, "link silences"),
                              ("ignored", th.max_ignored,
                               "messages or fields the autopilot ignored")):
        total = sum(getattr(m, name) or 0 for m in measures)
        if total > limit:
            out.append(f"{total} {what}")
    return out


_MAX_LAG_SAMPLES = 1_000_000     # hours of clock ticks


def _p95(values: list[float]) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.95 * len(ordered)))]


@dataclass
class _One:
    status: VehicleStatus | None = None
    last_beacon: Beacon | None = None
    travelled_m: float = 0.0
    max_lag_s: float | None = None
    lag_s: float | None = None
    lags: list[float] = field(default_factory=list)     # one per clock tick


@dataclass
class AircraftTracker:
    """The aircraft measures ``rdv up`` keeps as beacons, statuses and clocks arrive."""

    ids: frozenset[int]
    per: dict[int, _One] = field(default_factory=dict)
    # Aircraft whose vehicles keep a clock of their own (an autopilot, a SITL): their
    # vehicle time says nothing of a lag behind the world's clock.
    own_clocks: frozenset[int] = frozenset()
    bridge_stats: dict[int, dict[str, Any]] = field(default_factory=dict)

    def _one(self, i: int) -> _One:
        return self.per.setdefault(i, _One())

    def on_beacon(self, b: Beacon, clock_t: float | None) -> None:
        one = self._one(b.src)
        prev = one.last_beacon
        if prev is not None and b.t > prev.t:
            one.travelled_m += math.dist(prev.position, b.position)
        if prev is None or b.t >= prev.t:
            one.last_beacon = b
        if clock_t is not None:
            self.on_clock_for(one, clock_t, b.src not in self.own_clocks)

    def on_clock(self, clock_t: float) -> None:
        for i, one in self.per.items():
            self.on_clock_for(one, clock_t, i not in self.own_clocks)

    @staticmethod
    def on_clock_for(one: _One, clock_t: float, follows_clock: bool = True) -> None:
        """The lag of one aircraft at world clock ``clock_t``: since its last beacon (a
        vehicle gone quiet), and, for a vehicle that follows the world's clock, how far
        its own time is behind the swarm's (its agent stamps fixes with the world's
        clock, and says the vehicle's time in its status)."""
        if one.last_beacon is None:
            return
        lag = max(0.0, clock_t - one.last_beacon.t)
        s = one.status
        if follows_clock and s is not None and s.vehicle_t is not None:
            lag = max(lag, s.t - s.vehicle_t)
        one.lag_s = lag
        one.max_lag_s = lag if one.max_lag_s is None else max(one.max_lag_s, lag)
        if len(one.lags) < _MAX_LAG_SAMPLES:
            one.lags.append(lag)

    def on_status(self, s: VehicleStatus) -> None:
        one = self._one(s.src)
        if one.status is None or (s.t, s.seq) >= (one.status.t, one.status.seq) or s.final:
            one.status = s

    def flying(self) -> int:
        return sum(1 for i in self.ids if i in self.per and self.per[i].last_beacon is not None)

    def measures(self) -> list[AircraftMeasures]:
        out = []
        for i in sorted(self.ids):
            one = self.per.get(i, _One())
            s = one.status
            stats = self.bridge_stats.get(i)
            vehicle = (stats or {}).get("vehicle", {})
            out.append(AircraftMeasures(
                agent_id=i, command_rate_hz=s.command_rate_hz if s else None,
                expected_rate_hz=s.expected_rate_hz if s else None,
                refused=s.refused if s else 0, failsafe_entries=s.failsafe_entries if s else 0,
                silences=s.silences if s else 0, max_bridge_lag_s=one.max_lag_s,
                ignored=vehicle.get("ignored_total") if stats else None,
                lag_p95_s=_p95(one.lags)))
        return out

    def progress(self, orbit: Any) -> str:
        """``aircraft 4/4 spread 812 m, farthest 1200 m from the centre, commands 1.0 Hz,
        failsafes 0, lag 0.2 s``."""
        rates = [one.status.command_rate_hz for one in self.per.values() if one.status]
        fails = sum(one.status.failsafe_entries for one in self.per.values() if one.status)
        lags = [one.lag_s for one in self.per.values() if one.lag_s is not None]
        parts = [f"aircraft {self.flying()}/{len(self.ids)}"]
        if orbit is not None:
            parts.append(f"spread {orbit.spread_m:7.0f} m, farthest "
                         f"{max(orbit.distances_m):6.0f} m from the centre")
        parts.append(f"commands {min(rates):.2f} Hz" if rates else "commands -")
        parts.append(f"failsafes {fails}")
        parts.append(f"lag {max(lags):.1f} s" if lags else "lag -")
        return "  ".join(parts)

    def summary(self, th: DegradationThresholds) -> dict[str, Any]:
        ms = self.measures()
        per: dict[str, Any] = {}
        for m in ms:
            one = self.per.get(m.agent_id, _One())
            b = one.last_beacon
            s = one.status
            stats = self.bridge_stats.get(m.agent_id)
            per[str(m.agent_id)] = {
                "travelled_m": one.travelled_m if b is not None else None,
                "final_position": list(b.position) if b is not None else None,
                "interface": s.interface if s else None, "mode": s.mode if s else None,
                "commands_sent": s.commands_sent if s else 0,
                "command_rate_hz": m.command_rate_hz, "expected_rate_hz": m.expected_rate_hz,
                "refused": m.refused, "failsafe_entries": m.failsafe_entries,
                "silences": m.silences, "max_bridge_lag_s": m.max_bridge_lag_s,
                "lag_p95_s": m.lag_p95_s,
                "bridge": None if stats is None else {
                    "autopilot": stats.get("autopilot"),
                    "real_time_factor": stats.get("real_time_factor"),
                    "clock_slips": stats.get("clock_slips"),
                    "failsafe_entries": stats.get("vehicle", {}).get("failsafe_entries"),
                    "ignored_total": stats.get("vehicle", {}).get("ignored_total"),
                    "ignored": stats.get("vehicle", {}).get("ignored"),
                    "signed": stats.get("signed"),
                    "link": stats.get("link")}}
        return {"flying": self.flying(), "aircraft": per,
                "degraded": degradations(ms, th), "thresholds": th.__dict__}
