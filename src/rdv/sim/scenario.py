"""A whole-swarm run configured by a scenario file (``rdv sim --scenario``): one
vocabulary for ``rdv up`` and the simulator.

The simulator takes the scenario's agents (their kind, ε, L, gains a, control table and
start poses), the kind's body table ``[world.bodies.<kind>]``, the world step dt, the
bodies' sizes and the separation they keep, and the convergence rule (δ, hold, timeout
as a step limit; gathered, with R_g, for bodies with a size). It runs one protocol setting
for the whole swarm, so the agents must share kind, ε, L, gains and control table
(``rdv up`` runs mixed swarms). What it has no equivalent for is listed by
:func:`config_from_scenario`, so the caller can say so: the network impairment (its
agents hear each other at once and without loss; ``--delay`` is its own delay), the
beacon and control rates (its agents act every dt), late joins (everyone starts at
t = 0), the world's physics bounds when the scenario sets them (``max_body_speed``,
``extent``: they bound what the world is sent by agents it cannot trust, and every
command here is the simulator's own, by the paper's equations), and the process-only
settings (pacing, odometry and clock rates, failsafe and lockstep timeouts), which cannot
change its outcome and are not listed.
"""

from __future__ import annotations

import math
from typing import Any

import msgspec

from rdv.comms.config import ConfigError
from rdv.comms.impairment import ImpairmentConfig
from rdv.kinds import KINDS
from rdv.scenario import AgentSpec, Scenario, WorldSettings
from rdv.sim.core import SimConfig

__all__ = ["config_from_scenario"]


def config_from_scenario(scn: Scenario, **overrides: Any) -> tuple[SimConfig, list[str]]:
    """The run's config (with ``overrides`` of SimConfig fields the scenario does not
    set), and what of the scenario it leaves out, one phrase each."""
    first = _one_setting(scn)
    p = first.params
    kind = KINDS[p.kind]
    body_table = dict(dict(scn.world.body_params).get(p.kind, ()))
    dt = scn.world.dt_s
    fields: dict[str, Any] = dict(
        dynamics=p.kind, dim=scn.dim, eps_m=p.eps_m, L=p.L, gain=p.gains[0], dt_s=dt,
        delta_m=scn.convergence.delta_m, hold_s=scn.convergence.hold_s,
        max_steps=math.ceil(scn.convergence.timeout_s / dt - 1e-9),
        control=kind.control_params(dict(p.control)),
        body=kind.body.params(body_table),
        start=tuple(a.pose for a in scn.agents))
    if scn.sized:
        fields.update(radius_m=tuple(a.radius_m for a in scn.agents),
                      gather_radius_m=scn.gather_radius_m)
    if scn.separation is not None:
        fields.update(gap_m=scn.separation.gap_m, keep_rate_per_s=scn.separation.rate_per_s)
    try:
        config = SimConfig(**{**fields, **overrides})
    except ConfigError as err:
        raise ConfigError(err.field, str(err).split(": ", 1)[-1], scn.source) from None
    return config, _left_out(scn, config)


def _one_setting(scn: Scenario) -> AgentSpec:
    agents = scn.agents
    first = agents[0]
    for a in agents:
        kind = KINDS[a.params.kind]
        if kind.body is None or kind.sim_params is None:
            raise ConfigError("agents", f"agent {a.agent_id} is {a.params.kind}: it flies a "
                              "MAVLink vehicle, which the simulator has no body for (run it "
                              "with rdv up)", scn.source)
        if len(set(a.params.gains)) > 1:
            raise ConfigError("agents", f"agent {a.agent_id} has one gain per rank "
                              f"{a.params.gains}: the simulator takes one gain a",
                              scn.source)
        for name, what in (("kind", "kind"), ("eps_m", "ε"), ("L", "L"),
                           ("gains", "gains"), ("control", "control table")):
            mine, theirs = getattr(a.params, name), getattr(first.params, name)
            if mine != theirs:
                raise ConfigError("agents", f"agent {a.agent_id}'s {what} is {mine!r}, agent "
                                  f"{first.agent_id}'s {theirs!r}: the simulator runs one "
                                  "setting for the whole swarm (run this scenario with rdv up)",
                                  scn.source)
    return first


def _left_out(scn: Scenario, config: SimConfig) -> list[str]:
    out = []
    if msgspec.structs.replace(scn.impairment, seed=0) != ImpairmentConfig():
        imp = scn.impairment
        parts = [f"loss {imp.loss:g}" if imp.loss else "",
                 "bursty loss" if imp.ge is not None else "",
                 f"delay {imp.delay_s:g} s" if imp.delay_s else "",
                 f"jitter {imp.jitter_s:g} s" if imp.jitter_s else "",
                 f"range {imp.range_m:g} m" if math.isfinite(imp.range_m) else ""]
        out.append(f"the network impairment ({', '.join(x for x in parts if x)}): the "
                   "simulator's agents hear each other at once and without loss")
    periods = {a.params.control_period_s for a in scn.agents}
    if any(abs(t - config.dt_s) > 1e-12 for t in periods):
        out.append(f"the control rate ({', '.join(f'{1 / t:g} Hz' for t in sorted(periods))}): "
                   f"the simulator's agents act every dt = {config.dt_s:g} s")
    w, default = scn.world, WorldSettings()
    if (w.max_body_speed_mps, w.extent_m) != (default.max_body_speed_mps, default.extent_m):
        out.append(f"the world's physics bounds (max_body_speed {w.max_body_speed_mps:g} m/s, "
                   f"extent {w.extent_m:g} m): the simulator computes every command itself "
                   "and bounds none")
    late = [a.agent_id for a in scn.agents if a.join_at_s > 0.0]
    if late:
        out.append(f"late joins (agents {', '.join(map(str, late))}): every agent starts at "
                   "t = 0")
    return out
