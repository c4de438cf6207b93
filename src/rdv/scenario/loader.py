"""Scenario files (TOML): the swarm, the world's rules, impairment, convergence.

``load_scenario(path)`` returns a validated, frozen :class:`Scenario`, or raises
ConfigError naming the file and the field (``ten.toml: agents[3].eps: must be ≥ 0``);
with several errors, :class:`ConfigErrors`, every one of them, one line each (``rdv
scenario check FILE`` prints them). Unknown keys are errors too, so a typo never passes
silently. The format is also a JSON Schema, :func:`scenario_schema`, rendered from the
tables the loader reads with (``rdv scenario schema``; docs/scenario.schema.json).
Shipped scenarios live in ``rdv/scenario/scenarios/`` and can be named without the path:
``rdv up ten``.

Format (every key optional except the agents; units: m, s, Hz)::

    name = "ten"                  # default: the file's stem
    description = "..."
    dim = 2                       # M, 1..3

    [world]
    dt = 0.01                     # integration step, sim s (100 Hz)
    speed = 0.0                   # default for `rdv up` (0: lockstep, as fast as possible)
    odom_rate = 10.0              # odometry per sim second (more when agents ask)
    metrics_rate = 4.0
    clock_rate = 10.0
    command_timeout = 0.5         # failsafe: zero command when the latest is older
    lockstep_deadline = 2.0       # wall s to wait for one agent's command in lockstep
    start_timeout = 60.0          # wall s to wait for the agents to join
    max_body_speed = 1e4          # m/s: no body moves faster on its agent's commands
    extent = 1e6                  # m: a body beyond ±extent on an axis has failed
    [world.bodies.double_integrator]   # per-kind body parameters (the kinds: rdv/kinds/)
    [world.radius]                # body radius per kind, m (none: the paper's point model)
    car = 0.3

    [convergence]
    delta = 0.1                   # δ: converged when the diameter ≤ δ ...
    hold = 1.0                    # ... for this long (sim s)
    timeout = 300.0               # sim s; `rdv up --timeout` overrides
    eps = 1.0                     # ε for d_xm (default: the agents' ε if shared, else min)
    gather_radius = 2.5           # R_g, for bodies with a size (see below)

    [separation]                  # the agents keep their bodies apart (rdv.math.separation)
    gap = 0.1                     # s: the gap between bodies, m; each agent keeps
                                  # D = 2·(largest radius) + s to every agent it hears
    rate = 2.0                    # γ, the barrier rate, 1/s (γ / control_rate < 1)

    [agent_defaults]              # for every agent unless it says otherwise
    kind = "single_integrator"
    eps = 1.0
    L = 1
    gains = 1.0                   # or one per rank: [1.0, 0.5]
    rate = 10.0                   # beacon rate
    control_rate = 10.0           # guidance/command rate (≥ rate; default: rate)
    stale = 2.0                   # neighbour-table staleness, sim s
    radius = 0.2                  # the body's radius, m (overrides [world.radius])
    [agent_defaults.control]      # the kind's controller parameters

    [impairment]                  # every agent's receive path
    loss = 0.0
    delay = 0.0
    jitter = 0.0
    range = 15.0                  # omit for unlimited
    seed = 0
    [impairment.gilbert_elliott]
    p_gb = 0.05
    p_bg = 0.3
    loss_good = 0.0
    loss_bad = 1.0

    geodetic_origin = [47.4, 8.5, 400.0]   # lat°, lon°, alt m: the swarm's one local
                                  # ENU frame (required with fixed_wing agents)

    [[agents]]                    # explicit agents ...
    id = 0
    position = [1.0, 2.0]
    heading = 0.0                 # optional
    join_at = 0.0                 # sim s; `rdv up` starts it then (late join)
    # and any [agent_defaults] key to override it

Fixed-wing agents (``kind = "fixed_wing"``) fly a MAVLink vehicle (a ``rdv uav-bridge``
that ``rdv up`` starts for each), not a world body: they need ``dim = 3``, a
``geodetic_origin``, ids 1..254 (the MAVLink system id) and a position whose z is the
altitude above the origin (held throughout, so the scenario separates them); heading
is ENU (counter-clockwise from east). Extra keys, also in [agent_defaults]:
``aircraft`` (JSBSim model, default "c172x"), ``airspeed`` (start TAS m/s, default the
control's cruise_mps), ``backend`` ("jsbsim" or "pointmass"). Every fixed-wing agent
must share one loiter radius. An agent takes over its vehicle only once it is armed and
airborne; ``launch = true`` in its control table (or ``rdv agent --launch``) has it take
the vehicle off first, to ``launch_alt_m`` above home (default 50; rdv.mavlink.launch).
Convergence for them: every aircraft within R + δ of one
common centre (rdv.math.metrics.orbit_convergence), held for ``hold``.

    [random_agents]               # ... and/or generated ones (after the explicit ones)
    count = 30
    box = 30.0                    # uniform in [0, box]^M (or [lo, hi])
    seed = 1
    first_id = 0

Bodies with a size. A radius (per kind in ``[world.radius]``, or per agent) makes the
bodies discs: the world counts contacts (two bodies closer than the sum of their radii).
``[separation]`` makes every agent keep D = 2·r_max + gap to every agent it hears, with
no planner (rdv.math.separation); it needs ε > D for every agent (2·R_g or more works
best: see the scenario ``cars``). Convergence of such a scenario is *gathered*: every
body within R_g of one common centre and no contact, held for ``hold`` (δ is then
unused); R_g is ``gather_radius``, or by default rdv.math.metrics.gathering_radius_m(N,
D) (D = the largest r_i + r_j without a gap). Such scenarios are planar (dim ≤ 2), their
start poses must not be in contact, and generated agents are drawn again until none is
closer than D to another; a scenario whose agents keep a separation with ε < 2·R_g is
warned about (clumps may jam).
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.comms.impairment import ImpairmentConfig
from rdv.comms.messages import MAX_ABS_VELOCITY_MPS
from rdv.comms.receive import future_bound_s
from rdv.kinds import KINDS, InitialPose
from rdv.kinds.fixed_wing import VehicleSpec
from rdv.math.geodesy import GeodeticPoint
from rdv.math.separation import keep_distance_m
from rdv.scenario.agent import AgentParams
from rdv.scenario.checks import (
    _check_sized,
    _gather_warnings,
    _L_warnings,
    _spread,
    _stale_warnings,
    _vehicle_spec,
)
from rdv.scenario.format import (
    _AGENT,
    _AGENT_ENTRY,
    _BAD,
    _CONVERGENCE,
    _ENTRY,
    _RADIUS,
    _RANDOM_AGENTS,
    _SEPARATION,
    _TOP,
    _VEHICLE,
    _WORLD,
    MAX_L,
    ConfigErrors,
    _Ctx,
    _Errors,
    _impairment,
    _kind_fn,
    _vector,
    scenario_schema,
)

__all__ = ["MAX_L", "SCENARIO_DIR", "AgentSpec", "ConfigErrors", "Convergence", "Scenario",
           "SeparationSettings", "VehicleSpec", "WorldSettings", "find_scenario",
           "load_scenario", "parse_scenario", "scenario_schema", "shipped_scenarios"]

SCENARIO_DIR = Path(__file__).with_name("scenarios")
# Kinds whose body is a MAVLink vehicle (rdv up starts a bridge for each), not the world's.
VEHICLE_KINDS = tuple(name for name, kind in KINDS.items() if kind.flies_a_vehicle)


@dataclass(frozen=True)
class WorldSettings:
    dt_s: float = 0.01
    speed: float = 0.0
    odom_rate_hz: float = 10.0
    metrics_rate_hz: float = 4.0
    clock_rate_hz: float = 10.0
    command_timeout_s: float = 0.5
    lockstep_deadline_wall_s: float = 2.0
    start_timeout_wall_s: float = 60.0
    body_params: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    max_body_speed_mps: float = MAX_ABS_VELOCITY_MPS
    extent_m: float = 1.0e6


@dataclass(frozen=True)
class Convergence:
    delta_m: float = 0.1
    hold_s: float = 1.0
    timeout_s: float = 300.0
    eps_m: float | None = None
    gather_radius_m: float | None = None


@dataclass(frozen=True)
class SeparationSettings:
    """The gap s (m) every agent keeps between bodies, and the barrier rate γ (1/s)."""

    gap_m: float
    rate_per_s: float = 2.0


@dataclass(frozen=True)
class AgentSpec:
    """One agent: its parameters (which include its impairment), pose and join time."""

    params: AgentParams
    pose: InitialPose
    join_at_s: float = 0.0
    vehicle: VehicleSpec | None = None
    radius_m: float = 0.0

    @property
    def agent_id(self) -> int:
        return self.params.agent_id


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    dim: int
    agents: tuple[AgentSpec, ...]
    world: WorldSettings = field(default_factory=WorldSettings)
    convergence: Convergence = field(default_factory=Convergence)
    impairment: ImpairmentConfig = field(default_factory=ImpairmentConfig)
    description: str = ""
    geodetic_origin: GeodeticPoint | None = None
    warnings: tuple[str, ...] = ()     # one line each: what the scenario may not carry
    separation: SeparationSettings | None = None

    @property
    def sized(self) -> bool:
        """Bodies with a size, or a separation to keep: convergence is "gathered"."""
        return self.separation is not None or any(a.radius_m > 0.0 for a in self.agents)

    @property
    def radii_m(self) -> dict[int, float]:
        return {a.agent_id: a.radius_m for a in self.agents}

    @property
    def keep_m(self) -> float:
        """The centre distance D the agents keep: 2·r_max + gap; without a separation,
        the largest r_i + r_j (what contact means), m."""
        return keep_distance_m([a.radius_m for a in self.agents],
                               self.separation.gap_m if self.separation is not None else 0.0)

    @property
    def gather_radius_m(self) -> float | None:
        """R_g of a sized scenario (given, or the default of N and D); None otherwise."""
        if not self.sized:
            return None
        if self.convergence.gather_radius_m is not None:
            return self.convergence.gather_radius_m
        from rdv.math.metrics import gathering_radius_m

        return gathering_radius_m(len(self.agents), self.keep_m)

    @property
    def vehicle_agents(self) -> tuple[AgentSpec, ...]:
        """The agents that fly a MAVLink vehicle (no world body)."""
        return tuple(a for a in self.agents if a.params.kind in VEHICLE_KINDS)

    @functools.cached_property
    def vehicle_ids(self) -> frozenset[int]:
        """The ids of :attr:`vehicle_agents`."""
        return frozenset(a.agent_id for a in self.vehicle_agents)

    @property
    def loiter_radius_m(self) -> float | None:
        """The fixed-wing agents' common orbit radius R (None without such agents)."""
        v = self.vehicle_agents
        return _loiter_radius(v[0].params) if v else None

    def agent(self, agent_id: int) -> AgentSpec:
        for a in self.agents:
            if a.agent_id == agent_id:
                return a
        raise KeyError(agent_id)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(a.agent_id for a in self.agents)

    @property
    def future_s(self) -> float:
        """How far after the clock it follows an observer (``rdv up``, the monitor) lets a
        stamp be: the agents' bound (:func:`rdv.comms.receive.future_bound_s`), the
        largest of them."""
        return max(a.params.future_s for a in self.agents)

    @property
    def metrics_eps_m(self) -> float:
        if self.convergence.eps_m is not None:
            return self.convergence.eps_m
        return min((a.params.eps_m for a in self.agents), default=0.0)


# --------------------------------------------------------------------------- loading


def shipped_scenarios() -> list[Path]:
    return sorted(SCENARIO_DIR.glob("*.toml"))


def find_scenario(name_or_path: str | Path) -> Path:
    """A path as given, or the shipped scenario of that name (``ten`` → scenarios/ten.toml)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    for cand in (SCENARIO_DIR / p.name, SCENARIO_DIR / f"{p.name}.toml"):
        if cand.is_file() and str(p.parent) in ("", "."):
            return cand
    names = ", ".join(s.stem for s in shipped_scenarios())
    raise ConfigError("scenario", f"no such file: {name_or_path} (shipped: {names})")


def load_scenario(path: str | Path) -> Scenario:
    p = find_scenario(path)
    src = str(p)
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("toml", f"not valid TOML ({err})", src) from None
    except RecursionError:
        raise ConfigError("toml", "nested deeper than a scenario can be (arrays or tables "
                          "within each other beyond the parser's limit)", src) from None
    except UnicodeDecodeError as err:
        raise ConfigError("toml", f"not a TOML file: byte {err.start} is not UTF-8 text",
                          src) from None
    except OSError as err:
        raise ConfigError("scenario", f"cannot read ({err.strerror})", src) from None
    return parse_scenario(data, src, default_name=p.stem)


def _vehicle_fields(ctx: _Ctx) -> dict[str, Any]:
    return ctx.read(_VEHICLE)


def _loiter_radius(params: AgentParams) -> float:
    return float(KINDS[params.kind].control_params(dict(params.control)).loiter_radius_m)


def _agent_fields(ctx: _Ctx) -> dict[str, Any]:
    out = ctx.read(_AGENT)
    control = ctx.sub("control")
    if control is not None and control.ok:
        out["control"] = tuple(sorted(control.data.items()))
    return out


def _world(wctx: _Ctx | None) -> WorldSettings:
    if wctx is None:
        return WorldSettings()
    wctx.only(_WORLD)
    body_params: list[tuple[str, tuple[tuple[str, Any], ...]]] = []
    bctx = wctx.sub("bodies")
    if bctx is not None:
        for kind, table in bctx.data.items():
            if bctx.get(kind, lambda _v, f, k=kind: _kind_fn(k, f), _BAD) is _BAD:
                continue
            kctx = _Ctx(table, bctx.path(kind), bctx.errors)
            if not kctx.ok:
                continue
            try:
                if KINDS[kind].body is None:
                    raise ConfigError(kind, "flies a MAVLink vehicle: the world has no "
                                      "body of this kind")
                KINDS[kind].body.params(dict(kctx.data))
            except ConfigError as err:
                kctx.errors.add_error(err, kctx.where)
                continue
            body_params.append((kind, tuple(sorted(kctx.data.items()))))
    return WorldSettings(**wctx.read(_WORLD), body_params=tuple(body_params))


# One agent as read, before it is built: where it is in the file, its fields (defaults
# and its own), its start pose and its join time.
_Raw = tuple[str, dict[str, Any], InitialPose, float]


def parse_scenario(data: Mapping[str, Any], source: str, default_name: str = "scenario"
                   ) -> Scenario:
    """Validate a parsed TOML document (see the module docstring for the format). Every
    error is reported: :class:`ConfigErrors`, one line each, when there are several."""
    errors = _Errors(source)
    top = _Ctx(dict(data), "", errors)
    top.only(_TOP)
    head = top.read(_TOP)
    origin = head.get("geodetic_origin")
    dim = head.get("dim", 2)
    wctx = top.sub("world")
    world = _world(wctx)
    kind_radius = _kind_radius(wctx.sub("radius") if wctx is not None else None)
    conv = Convergence()
    cctx = top.sub("convergence")
    if cctx is not None:
        cctx.only(_CONVERGENCE)
        conv = Convergence(**cctx.read(_CONVERGENCE))
    separation = None
    sctx = top.sub("separation")
    if sctx is not None and sctx.ok:
        sctx.only(_SEPARATION)
        separation = SeparationSettings(**{"gap_m": 0.0, **sctx.read(_SEPARATION)})
    impairment = _impairment(top.sub("impairment"))
    defaults: dict[str, Any] = {}
    vehicle_defaults: dict[str, Any] = {}
    dctx = top.sub("agent_defaults")
    before = len(errors.found)
    if dctx is not None:
        dctx.only({**_AGENT, **_VEHICLE})
        defaults = _agent_fields(dctx)
        vehicle_defaults = _vehicle_fields(dctx)
    # An agent with a bad key is not built (its other checks would only echo the error).
    defaults_ok = len(errors.found) == before
    seen: dict[int, str] = {}
    raw, vehicle_fields = _explicit_agents(data, errors, dim, (defaults, defaults_ok),
                                           vehicle_defaults, seen)
    raw += _random_agents(top.sub("random_agents"), raw, seen, (defaults, defaults_ok),
                          kind_radius, separation, dim)
    if not raw and not errors.found:
        errors.add("agents", "the scenario has no agents ([[agents]] or [random_agents])")
    radius = {where: _radius_of(f, kind_radius) for where, f, _, _ in raw}
    keep = None
    if separation is not None and radius:
        keep = keep_distance_m(list(radius.values()), separation.gap_m)
        if keep <= 0.0:
            errors.add("separation.gap", "with no body radius the gap must be > 0")
            keep = None
    extra = {} if keep is None or separation is None else dict(
        keep_m=keep, keep_rate_per_s=separation.rate_per_s)
    agents = _built_agents(raw, radius, extra, impairment, world, errors, (dim, origin),
                           lambda where: vehicle_fields.get(where, vehicle_defaults))
    _check_agents(agents, keep is not None or any(radius.values()), dim, errors)
    errors.raise_if_any()
    return Scenario(name=head.get("name", default_name), source=source, dim=dim,
                    agents=tuple(agents), world=world, convergence=conv,
                    impairment=impairment, description=head.get("description", ""),
                    geodetic_origin=origin,
                    warnings=(*_stale_warnings(agents, source), *_L_warnings(agents, source),
                              *_gather_warnings(agents, keep, conv, source)),
                    separation=separation)


def _kind_radius(rctx: _Ctx | None) -> dict[str, float]:
    """[world.radius]: a body radius per kind, m."""
    out: dict[str, float] = {}
    if rctx is not None:
        for kind in rctx.data:
            if rctx.get(kind, lambda _v, f, k=kind: _kind_fn(k, f), _BAD) is _BAD:
                continue
            if (r := rctx.get(kind, _RADIUS, _BAD)) is not _BAD:
                out[kind] = r
    return out


def _explicit_agents(data: Mapping[str, Any], errors: _Errors, dim: int,
                     agent_defaults: tuple[dict[str, Any], bool],
                     vehicle_defaults: dict[str, Any], seen: dict[int, str]
                     ) -> tuple[list[_Raw], dict[str, dict[str, Any]]]:
    """The [[agents]] entries as read (none is kept when the defaults were bad: (defaults,
    whether they are good)), and each one's vehicle fields; ``seen`` gets every id used."""
    defaults, defaults_ok = agent_defaults
    raw: list[_Raw] = []
    vehicle_fields: dict[str, dict[str, Any]] = {}
    agents_data = data.get("agents", [])
    if not isinstance(agents_data, list):
        errors.add("agents", "must be an array of tables ([[agents]])")
        agents_data = []
    for n, entry in enumerate(agents_data):
        before = len(errors.found)
        actx = _Ctx(entry, f"agents[{n}]", errors)
        if not actx.ok:
            continue
        actx.only(_AGENT_ENTRY)
        vehicle_fields[actx.where] = {**vehicle_defaults, **_vehicle_fields(actx)}
        complete = actx.require("id", "position")
        vals = actx.read(_ENTRY)
        agent_id = vals.get("id")
        if agent_id is not None and agent_id in seen:
            actx.error("id", f"{agent_id} is already used by {seen[agent_id]}")
            agent_id = None
        position = actx.get("position", _vector(dim))
        velocity = actx.get("velocity", _vector(dim))
        fields_ = {**defaults, **_agent_fields(actx), "agent_id": agent_id}
        if agent_id is None or position is None or not complete:
            continue
        seen[agent_id] = actx.where
        pose = InitialPose(position=position, heading=vals.get("heading"), velocity=velocity)
        if defaults_ok and len(errors.found) == before:
            raw.append((actx.where, fields_, pose, vals.get("join_at_s", 0.0)))
    return raw, vehicle_fields


def _random_agents(rctx: _Ctx | None, raw: list[_Raw], seen: dict[int, str],
                   agent_defaults: tuple[dict[str, Any], bool],
                   kind_radius: Mapping[str, float], separation: SeparationSettings | None,
                   dim: int) -> list[_Raw]:
    """The [random_agents] as read (none kept when the defaults were bad), placed after
    the explicit ones ``raw`` (and, with sizes, apart from them and each other)."""
    defaults, defaults_ok = agent_defaults
    out: list[_Raw] = []
    if rctx is None or not rctx.ok:
        return out
    rctx.only(_RANDOM_AGENTS)
    vals = rctx.read(_RANDOM_AGENTS)
    if not (rctx.require("count") and "count" in vals):
        return out
    box = vals.get("box", (0.0, 30.0))
    first = vals.get("first_id", 0)
    count = vals["count"]
    rng = np.random.default_rng(vals.get("seed", 0))
    r_gen = _radius_of(defaults, kind_radius)
    if separation is None and r_gen == 0.0 and not any(
            _radius_of(f, kind_radius) for _, f, _, _ in raw):
        pos = rng.uniform(box[0], box[1], size=(count, dim))
    else:
        apart = keep_distance_m(
            [r_gen, *(_radius_of(f, kind_radius) for _, f, _, _ in raw)],
            separation.gap_m if separation is not None else 0.0)
        placed = [np.asarray(p.position) for _, _, p, _ in raw]
        pos = _spread(rng, count, dim, box, apart, placed, rctx)
    for k in range(count if pos is not None else 0):
        agent_id = first + k
        if agent_id in seen:
            rctx.error("first_id", f"generated id {agent_id} is already used by "
                       f"{seen[agent_id]}")
            break
        seen[agent_id] = f"random_agents[{k}]"
        if defaults_ok:
            out.append((f"random_agents[{k}]", {**defaults, "agent_id": agent_id},
                        InitialPose(position=tuple(pos[k].tolist())), 0.0))
    return out


def _built_agents(raw: list[_Raw], radius: Mapping[str, float], extra: dict[str, Any],
                  impairment: ImpairmentConfig, world: WorldSettings, errors: _Errors,
                  frame: tuple[int, GeodeticPoint | None],
                  vehicle_fields: Callable[[str], dict[str, Any]]) -> list[AgentSpec]:
    """Each agent read, built (its parameters checked, ``extra`` added, its vehicle for a
    fixed-wing kind); an error of random agents is said once for all of them."""
    dim, origin = frame
    agents = []
    reported: set[str] = set()        # said once for all random agents, not per agent
    for where, fields_, pose, join_at in raw:
        fields_ = {**{k: v for k, v in fields_.items() if k != "radius"}, **extra}
        try:
            params = AgentParams(**fields_, impairment=impairment)
            params = dataclasses.replace(params, max_future_s=future_bound_s(
                params.control_period_s, 1.0 / world.clock_rate_hz))
        except ConfigError as err:
            key = err.field if where.startswith("random_agents") else f"{where}.{err.field}"
            if key not in reported:
                errors.add_error(err, where)
                reported.add(key)
            continue
        vehicle = None
        if params.kind in VEHICLE_KINDS:
            try:
                vehicle = _vehicle_spec(where, params, pose, dim, origin, vehicle_fields(where),
                                        errors.source)
            except ConfigError as err:
                if err.field not in reported:
                    errors.add_error(err)
                    reported.add(err.field)
                continue
        agents.append(AgentSpec(params=params, pose=pose, join_at_s=join_at, vehicle=vehicle,
                                radius_m=radius[where]))
    return agents


def _check_agents(agents: list[AgentSpec], sized: bool, dim: int, errors: _Errors) -> None:
    """What holds between agents: bodies with a size apart at the start, one agent at least
    starting at t = 0, one loiter radius for every fixed-wing agent."""
    if agents and sized:
        try:
            _check_sized(agents, dim, errors.source)
        except ConfigError as err:
            errors.add_error(err)
    if agents and not any(a.join_at_s == 0.0 for a in agents):
        errors.add("agents", "at least one agent must start at join_at = 0")
    radii = {a.agent_id: _loiter_radius(a.params) for a in agents
             if a.params.kind in VEHICLE_KINDS}
    if len({round(r, 6) for r in radii.values()}) > 1:
        errors.add("agent_defaults.control.loiter_radius_m", "every fixed_wing agent must "
                   "share one loiter radius (their neighbours' orbit centres are computed "
                   f"with it); got {radii}")


def _radius_of(fields_: Mapping[str, Any], kind_radius: Mapping[str, float]) -> float:
    """An agent's body radius: its own ``radius``, else its kind's in [world.radius]."""
    if "radius" in fields_:
        return float(fields_["radius"])
    return float(kind_radius.get(fields_.get("kind", "single_integrator"), 0.0))
