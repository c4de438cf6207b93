"""One agent's parameters, as a scenario (or ``rdv agent``'s flags) gives them."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rdv.comms.config import ConfigError, field_float, field_int
from rdv.comms.impairment import ImpairmentConfig
from rdv.comms.receive import future_bound_s
from rdv.kinds import KINDS
from rdv.math.separation import Separation

__all__ = ["AgentParams"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0     # id · 0.618… mod 1 spreads ids over [0, 1)


@dataclass(frozen=True)
class AgentParams:
    """Everything one agent needs. Lengths in metres, times in sim seconds, rates in Hz.

    eps_m, L, gains   ε, L and a_ij of eq. 4 (gains: one value, or one per rank 1..L).
    rate_hz           beacon rate (rdv agent --rate).
    control_rate_hz   guidance + command rate; None means the beacon rate. Must be ≥ it.
    stale_s           a table entry whose beacon arrived longer ago than this (sim time)
                      is dropped.
    status_rate_hz    status messages per sim second.
    max_future_s      messages stamped further than this ahead of the agent's clocks are
                      refused (``future``); None: :func:`rdv.comms.receive.future_bound_s`
                      of the control period (the scenario passes its world clock rate).
    control           the kind's control table (see rdv.kinds).
    impairment        the receive-path impairment at start (the scenario's).
    phase_s           the agent acts (guidance, command, beacon) at t = phase_s + k·T,
                      T the control period; None spreads the agents over the period by
                      id (golden-ratio sequence), so a swarm's beacons do not all leave
                      in one instant and every receiver drains them as they come rather
                      than in one burst of N − 1.
    keep_m            D, the centre distance the agent keeps to every agent it hears
                      (rdv.math.separation; None: it keeps none, the paper's point
                      model). Needs ε > D (agents held D apart would otherwise follow
                      each other and stand still).
    keep_rate_per_s   γ, the barrier rate of that separation; γ·T < 1 for the control
                      period T.
    """

    agent_id: int
    kind: str = "single_integrator"
    eps_m: float = 1.0
    L: int = 1
    gains: tuple[float, ...] = (1.0,)
    rate_hz: float = 10.0
    control_rate_hz: float | None = None
    stale_s: float = 2.0
    status_rate_hz: float = 2.0
    max_future_s: float | None = None
    control: tuple[tuple[str, Any], ...] = ()
    impairment: ImpairmentConfig = field(default_factory=ImpairmentConfig)
    phase_s: float | None = None
    keep_m: float | None = None
    keep_rate_per_s: float = 2.0

    def __post_init__(self) -> None:
        field_int(self.agent_id, "id", min_value=0, max_value=2**31 - 1)
        if self.kind not in KINDS:
            raise ConfigError("kind", f"unknown kind {self.kind!r}; this build has "
                              f"{', '.join(sorted(KINDS))}")
        field_float(self.eps_m, "eps", min_value=0.0)
        field_int(self.L, "L", min_value=1)
        if not isinstance(self.gains, tuple) or len(self.gains) not in (1, self.L):
            raise ConfigError("gains", f"must be one value or L = {self.L} values, "
                              f"got {self.gains!r}")
        for g in self.gains:
            field_float(g, "gains", min_value=0.0, min_exclusive=True)
        field_float(self.rate_hz, "rate", min_value=0.0, min_exclusive=True, max_value=1000.0)
        if self.control_rate_hz is not None:
            field_float(self.control_rate_hz, "control_rate", min_value=self.rate_hz,
                        max_value=1000.0)
        field_float(self.stale_s, "stale", min_value=0.0, min_exclusive=True)
        field_float(self.status_rate_hz, "status_rate", min_value=0.0, min_exclusive=True)
        if self.max_future_s is not None:
            field_float(self.max_future_s, "max_future", min_value=0.0, min_exclusive=True)
        if not isinstance(self.impairment, ImpairmentConfig):
            raise ConfigError("impairment", "must be an ImpairmentConfig")
        KINDS[self.kind].control_params(dict(self.control))
        if self.phase_s is not None:
            field_float(self.phase_s, "phase", min_value=0.0)
        field_float(self.keep_rate_per_s, "separation.rate", min_value=0.0, min_exclusive=True)
        if self.keep_m is not None:
            field_float(self.keep_m, "keep", min_value=0.0, min_exclusive=True)
            if not self.eps_m > self.keep_m:
                raise ConfigError("eps", f"ε = {self.eps_m:g} m must exceed the distance "
                                  f"the agents keep, D = {self.keep_m:g} m (2·largest radius "
                                  "+ gap): agents held D apart would follow each other and "
                                  "stand still")
            if self.keep_rate_per_s * self.control_period_s >= 1.0:
                raise ConfigError("separation.rate", f"γ·T = {self.keep_rate_per_s:g}·"
                                  f"{self.control_period_s:g} s ≥ 1: the sampled barrier "
                                  "would overshoot (raise the control rate or lower γ)")

    @property
    def separation(self) -> Separation | None:
        """What the agent keeps (rdv.math.separation), or None."""
        if self.keep_m is None:
            return None
        return Separation(keep_m=self.keep_m, rate_per_s=self.keep_rate_per_s)

    @property
    def control_period_s(self) -> float:
        return 1.0 / (self.control_rate_hz or self.rate_hz)

    @property
    def control_phase_s(self) -> float:
        """φ in [0, T): the offset of this agent's control instants φ + k·T."""
        T = self.control_period_s
        if self.phase_s is not None:
            return math.fmod(self.phase_s, T)
        return math.fmod(self.agent_id * _GOLDEN, 1.0) * T

    @property
    def beacon_period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def future_s(self) -> float:
        """How far ahead of the agent's clocks a stamp may be (sim s)."""
        if self.max_future_s is not None:
            return self.max_future_s
        return future_bound_s(self.control_period_s)
