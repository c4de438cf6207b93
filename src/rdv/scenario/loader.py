"""Scenario files (TOML): the swarm, the world's rules, impairment, convergence.

``load_scenario(path)`` returns a validated, frozen :class:`Scenario`, or raises
ConfigError naming the file and the field (``ten.toml: agents[3].eps: must be ≥ 0``).
Unknown keys are errors too, so a typo never passes silently. Shipped scenarios live in
``rdv/scenario/scenarios/`` and can be named without the path: ``rdv up ten``.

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
must share one loiter radius. Convergence for them: every aircraft within R + δ of one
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
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError, field_float, field_int, geodetic_origin
from rdv.comms.impairment import GilbertElliott, ImpairmentConfig, stale_time_warning
from rdv.comms.messages import MAX_ABS_POSITION_M
from rdv.comms.receive import future_bound_s
from rdv.kinds import KINDS, InitialPose
from rdv.kinds.fixed_wing import VEHICLE_BACKENDS, VehicleSpec
from rdv.math.geodesy import GeodeticPoint
from rdv.math.separation import keep_distance_m
from rdv.scenario.agent import AgentParams

__all__ = ["SCENARIO_DIR", "AgentSpec", "Convergence", "Scenario", "SeparationSettings",
           "VehicleSpec", "WorldSettings", "find_scenario", "load_scenario", "parse_scenario",
           "shipped_scenarios"]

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
    except OSError as err:
        raise ConfigError("scenario", f"cannot read ({err.strerror})", src) from None
    return parse_scenario(data, src, default_name=p.stem)


class _Ctx:
    """Reads one TOML table, naming the file and dotted field in every error."""

    def __init__(self, data: Any, where: str, source: str) -> None:
        self.where = where
        self.source = source
        if not isinstance(data, dict):
            raise ConfigError(where or "scenario", "must be a table", source)
        self.data = data

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(self.path(key), message, self.source)

    def only(self, allowed: tuple[str, ...]) -> None:
        for k in self.data:
            if k not in allowed:
                raise self.error(k, f"unknown key (allowed: {', '.join(allowed)})")

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, check: Callable[[Any, str], Any], default: Any = None) -> Any:
        if key not in self.data:
            return default
        try:
            return check(self.data[key], self.path(key))
        except ConfigError as err:
            raise ConfigError(err.field, str(err).split(": ", 1)[-1], self.source) from None

    def sub(self, key: str) -> _Ctx | None:
        if key not in self.data:
            return None
        return _Ctx(self.data[key], self.path(key), self.source)


def _num(lo: float | None = None, hi: float | None = None, lo_excl: bool = False
         ) -> Callable[[Any, str], float]:
    return lambda v, f: field_float(v, f, min_value=lo, max_value=hi, min_exclusive=lo_excl)


def _integer(lo: int | None = None, hi: int | None = None) -> Callable[[Any, str], int]:
    return lambda v, f: field_int(v, f, min_value=lo, max_value=hi)


def _string(v: Any, f: str) -> str:
    if not isinstance(v, str):
        raise ConfigError(f, f"must be a string, got {v!r}")
    return v


def _kind(v: Any, f: str) -> str:
    if v not in KINDS:
        raise ConfigError(f, f"unknown kind {v!r}; known: {', '.join(sorted(KINDS))}")
    return v


def _vector(dim: int) -> Callable[[Any, str], tuple[float, ...]]:
    def check(v: Any, f: str) -> tuple[float, ...]:
        if not isinstance(v, list) or len(v) != dim:
            raise ConfigError(f, f"must be a list of {dim} numbers (dim = {dim}), got {v!r}")
        return tuple(field_float(x, f, min_value=-MAX_ABS_POSITION_M,
                                 max_value=MAX_ABS_POSITION_M) for x in v)
    return check


def _gains(v: Any, f: str) -> tuple[float, ...]:
    vals = v if isinstance(v, list) else [v]
    if not vals:
        raise ConfigError(f, "must be a number or a non-empty list")
    return tuple(field_float(x, f, min_value=0.0, min_exclusive=True) for x in vals)


_AGENT_KEYS = ("kind", "eps", "L", "gains", "rate", "control_rate", "stale", "control",
               "radius")
_VEHICLE_KEYS = ("aircraft", "airspeed", "backend")


def _vehicle_fields(ctx: _Ctx) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if ctx.has("aircraft"):
        out["aircraft"] = ctx.get("aircraft", _string)
    if ctx.has("airspeed"):
        out["airspeed_mps"] = ctx.get("airspeed", _num(10.0, 150.0))
    if ctx.has("backend"):
        def backend(v: Any, f: str) -> str:
            if v not in VEHICLE_BACKENDS:
                raise ConfigError(f, f"must be one of {', '.join(VEHICLE_BACKENDS)}, "
                                  f"got {v!r}")
            return v
        out["backend"] = ctx.get("backend", backend)
    return out


def _loiter_radius(params: AgentParams) -> float:
    return float(KINDS[params.kind].control_params(dict(params.control)).loiter_radius_m)


def _agent_fields(ctx: _Ctx) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if ctx.has("kind"):
        out["kind"] = ctx.get("kind", _kind)
    if ctx.has("eps"):
        out["eps_m"] = ctx.get("eps", _num(0.0))
    if ctx.has("L"):
        out["L"] = ctx.get("L", _integer(1, 10_000))
    if ctx.has("gains"):
        out["gains"] = ctx.get("gains", _gains)
    if ctx.has("rate"):
        out["rate_hz"] = ctx.get("rate", _num(0.0, 1000.0, lo_excl=True))
    if ctx.has("control_rate"):
        out["control_rate_hz"] = ctx.get("control_rate", _num(0.0, 1000.0, lo_excl=True))
    if ctx.has("stale"):
        out["stale_s"] = ctx.get("stale", _num(0.0, lo_excl=True))
    control = ctx.sub("control")
    if control is not None:
        out["control"] = tuple(sorted(control.data.items()))
    return out


def _radius_field(ctx: _Ctx) -> dict[str, float]:
    return {"radius": ctx.get("radius", _num(0.0, 1e4))} if ctx.has("radius") else {}


def _impairment(ctx: _Ctx | None) -> ImpairmentConfig:
    if ctx is None:
        return ImpairmentConfig()
    ctx.only(("loss", "delay", "jitter", "range", "seed", "gilbert_elliott"))
    ge = None
    gctx = ctx.sub("gilbert_elliott")
    if gctx is not None:
        gctx.only(("p_gb", "p_bg", "loss_good", "loss_bad"))
        for k in ("p_gb", "p_bg"):
            if not gctx.has(k):
                raise gctx.error(k, "required")
        prob = _num(0.0, 1.0)
        try:
            ge = GilbertElliott(p_gb=gctx.get("p_gb", prob), p_bg=gctx.get("p_bg", prob),
                                loss_good=gctx.get("loss_good", prob, 0.0),
                                loss_bad=gctx.get("loss_bad", prob, 1.0))
        except ConfigError as err:
            raise gctx.error(err.field, str(err).split(": ", 1)[-1]) from None
    return ImpairmentConfig(loss=ctx.get("loss", _num(0.0, 1.0), 0.0), ge=ge,
                            delay_s=ctx.get("delay", _num(0.0, 1e6), 0.0),
                            jitter_s=ctx.get("jitter", _num(0.0, 1e6), 0.0),
                            range_m=ctx.get("range", _num(0.0, lo_excl=True), math.inf),
                            seed=ctx.get("seed", _integer(0, 2**63 - 1), 0))


def parse_scenario(data: Mapping[str, Any], source: str, default_name: str = "scenario"
                   ) -> Scenario:
    """Validate a parsed TOML document (see the module docstring for the format)."""
    top = _Ctx(dict(data), "", source)
    top.only(("name", "description", "dim", "world", "convergence", "agent_defaults",
              "impairment", "agents", "random_agents", "geodetic_origin", "separation"))
    origin = top.get("geodetic_origin", geodetic_origin, None)
    name = top.get("name", _string, default_name)
    dim = top.get("dim", _integer(1, 3), 2)

    world = WorldSettings()
    wctx = top.sub("world")
    if wctx is not None:
        wctx.only(("dt", "speed", "odom_rate", "metrics_rate", "clock_rate", "command_timeout",
                   "lockstep_deadline", "start_timeout", "bodies", "radius"))
        rate = _num(0.0, 10_000.0, lo_excl=True)
        body_params: list[tuple[str, tuple[tuple[str, Any], ...]]] = []
        bctx = wctx.sub("bodies")
        if bctx is not None:
            for kind, table in bctx.data.items():
                _kind(kind, bctx.path(kind))
                kctx = _Ctx(table, bctx.path(kind), source)
                try:
                    if KINDS[kind].body is None:
                        raise ConfigError(kind, "flies a MAVLink vehicle: the world has no "
                                          "body of this kind")
                    KINDS[kind].body.params(dict(kctx.data))
                except ConfigError as err:
                    raise kctx.error(err.field, str(err).split(": ", 1)[-1]) from None
                body_params.append((kind, tuple(sorted(kctx.data.items()))))
        world = WorldSettings(
            dt_s=wctx.get("dt", _num(0.0, 10.0, lo_excl=True), 0.01),
            speed=wctx.get("speed", _num(0.0, 1e6), 0.0),
            odom_rate_hz=wctx.get("odom_rate", rate, 10.0),
            metrics_rate_hz=wctx.get("metrics_rate", rate, 4.0),
            clock_rate_hz=wctx.get("clock_rate", rate, 10.0),
            command_timeout_s=wctx.get("command_timeout", _num(0.0, lo_excl=True), 0.5),
            lockstep_deadline_wall_s=wctx.get("lockstep_deadline", _num(0.0, lo_excl=True), 2.0),
            start_timeout_wall_s=wctx.get("start_timeout", _num(0.0), 60.0),
            body_params=tuple(body_params))

    kind_radius: dict[str, float] = {}
    rctx_w = wctx.sub("radius") if wctx is not None else None
    if rctx_w is not None:
        for kind in rctx_w.data:
            _kind(kind, rctx_w.path(kind))
            kind_radius[kind] = rctx_w.get(kind, _num(0.0, 1e4))

    conv = Convergence()
    cctx = top.sub("convergence")
    if cctx is not None:
        cctx.only(("delta", "hold", "timeout", "eps", "gather_radius"))
        conv = Convergence(delta_m=cctx.get("delta", _num(0.0, lo_excl=True), 0.1),
                           hold_s=cctx.get("hold", _num(0.0), 1.0),
                           timeout_s=cctx.get("timeout", _num(0.0, lo_excl=True), 300.0),
                           eps_m=cctx.get("eps", _num(0.0), None),
                           gather_radius_m=cctx.get("gather_radius", _num(0.0, lo_excl=True),
                                                    None))

    separation = None
    sctx = top.sub("separation")
    if sctx is not None:
        sctx.only(("gap", "rate"))
        separation = SeparationSettings(gap_m=sctx.get("gap", _num(0.0, 1e4), 0.0),
                                        rate_per_s=sctx.get("rate", _num(0.0, 1e3, lo_excl=True),
                                                            2.0))

    impairment = _impairment(top.sub("impairment"))
    defaults: dict[str, Any] = {}
    vehicle_defaults: dict[str, Any] = {}
    dctx = top.sub("agent_defaults")
    if dctx is not None:
        dctx.only((*_AGENT_KEYS, *_VEHICLE_KEYS))
        defaults = {**_agent_fields(dctx), **_radius_field(dctx)}
        vehicle_defaults = _vehicle_fields(dctx)

    raw: list[tuple[str, dict[str, Any], InitialPose, float]] = []
    vehicle_fields: dict[str, dict[str, Any]] = {}
    agents_data = data.get("agents", [])
    if not isinstance(agents_data, list):
        raise ConfigError("agents", "must be an array of tables ([[agents]])", source)
    seen: dict[int, str] = {}
    for n, entry in enumerate(agents_data):
        actx = _Ctx(entry, f"agents[{n}]", source)
        actx.only(("id", "position", "heading", "velocity", "join_at", *_AGENT_KEYS,
                   *_VEHICLE_KEYS))
        vehicle_fields[actx.where] = {**vehicle_defaults, **_vehicle_fields(actx)}
        for k in ("id", "position"):
            if not actx.has(k):
                raise actx.error(k, "required")
        agent_id = actx.get("id", _integer(0, 2**31 - 1))
        if agent_id in seen:
            raise actx.error("id", f"{agent_id} is already used by {seen[agent_id]}")
        seen[agent_id] = actx.where
        pose = InitialPose(position=actx.get("position", _vector(dim)),
                           heading=actx.get("heading", _num(-2 * math.pi, 2 * math.pi)),
                           velocity=actx.get("velocity", _vector(dim)))
        fields_ = {**defaults, **_agent_fields(actx), **_radius_field(actx),
                   "agent_id": agent_id}
        raw.append((actx.where, fields_, pose, actx.get("join_at", _num(0.0), 0.0)))

    rctx = top.sub("random_agents")
    if rctx is not None:
        rctx.only(("count", "box", "seed", "first_id"))
        if not rctx.has("count"):
            raise rctx.error("count", "required")
        count = rctx.get("count", _integer(1, 100_000))
        box = rctx.get("box", _box, (0.0, 30.0))
        seed = rctx.get("seed", _integer(0, 2**63 - 1), 0)
        first = rctx.get("first_id", _integer(0, 2**31 - 1), 0)
        rng = np.random.default_rng(seed)
        r_gen = _radius_of(defaults, kind_radius)
        if separation is None and r_gen == 0.0 and not any(
                _radius_of(f, kind_radius) for _, f, _, _ in raw):
            pos = rng.uniform(box[0], box[1], size=(count, dim))
        else:
            apart = keep_distance_m([r_gen, *(_radius_of(f, kind_radius) for _, f, _, _ in raw)],
                                    separation.gap_m if separation is not None else 0.0)
            placed = [np.asarray(p.position) for _, _, p, _ in raw]
            pos = _spread(rng, count, dim, box, apart, placed, rctx)
        for k in range(count):
            agent_id = first + k
            if agent_id in seen:
                raise rctx.error("first_id", f"generated id {agent_id} is already used by "
                                 f"{seen[agent_id]}")
            seen[agent_id] = f"random_agents[{k}]"
            raw.append((f"random_agents[{k}]", {**defaults, "agent_id": agent_id},
                        InitialPose(position=tuple(pos[k].tolist())), 0.0))
    if not raw:
        raise ConfigError("agents", "the scenario has no agents ([[agents]] or "
                          "[random_agents])", source)

    radius = {where: _radius_of(f, kind_radius) for where, f, _, _ in raw}
    keep = None
    if separation is not None:
        keep = keep_distance_m(list(radius.values()), separation.gap_m)
        if keep <= 0.0:
            raise ConfigError("separation.gap", "with no body radius the gap must be > 0",
                              source)
    agents = []
    for where, fields_, pose, join_at in raw:
        fields_ = {k: v for k, v in fields_.items() if k != "radius"}
        if keep is not None:
            fields_.update(keep_m=keep, keep_rate_per_s=separation.rate_per_s)
        try:
            params = AgentParams(**fields_, impairment=impairment)
            params = dataclasses.replace(params, max_future_s=future_bound_s(
                params.control_period_s, 1.0 / world.clock_rate_hz))
        except ConfigError as err:
            raise ConfigError(f"{where}.{err.field}", str(err).split(": ", 1)[-1],
                              source) from None
        vehicle = None
        if params.kind in VEHICLE_KINDS:
            vehicle = _vehicle_spec(where, params, pose, dim, origin,
                                    vehicle_fields.get(where, vehicle_defaults), source)
        agents.append(AgentSpec(params=params, pose=pose, join_at_s=join_at, vehicle=vehicle,
                                radius_m=radius[where]))
    if keep is not None or any(radius.values()):
        _check_sized(agents, dim, source)
    if not any(a.join_at_s == 0.0 for a in agents):
        raise ConfigError("agents", "at least one agent must start at join_at = 0", source)
    radii = {a.agent_id: _loiter_radius(a.params) for a in agents
             if a.params.kind in VEHICLE_KINDS}
    if len({round(r, 6) for r in radii.values()}) > 1:
        raise ConfigError("agent_defaults.control.loiter_radius_m", "every fixed_wing agent "
                          "must share one loiter radius (their neighbours' orbit centres are "
                          f"computed with it); got {radii}", source)
    return Scenario(name=name, source=source, dim=dim, agents=tuple(agents), world=world,
                    convergence=conv, impairment=impairment,
                    description=top.get("description", _string, ""), geodetic_origin=origin,
                    warnings=(*_stale_warnings(agents, source),
                              *_gather_warnings(agents, keep, conv, source)),
                    separation=separation)


def _stale_warnings(agents: list[AgentSpec], source: str) -> tuple[str, ...]:
    """One line per distinct way the agents' stale times cannot carry the impairment."""
    by_text: dict[str, list[int]] = {}
    for a in agents:
        p = a.params
        text = stale_time_warning(p.stale_s, p.beacon_period_s, p.impairment)
        if text is not None:
            by_text.setdefault(text, []).append(a.agent_id)
    return tuple(f"{source}: agents {_id_ranges(ids)}: {text}" for text, ids in by_text.items())


def _gather_warnings(agents: list[AgentSpec], keep_m: float | None, conv: Convergence,
                     source: str) -> tuple[str, ...]:
    """Agents that keep a separation with a priority zone too small to hold the gathered
    swarm (ε < 2·R_g): clumps of them may follow each other and jam."""
    if keep_m is None:
        return ()
    from rdv.math.metrics import gathering_radius_m

    r_g = conv.gather_radius_m or gathering_radius_m(len(agents), keep_m)
    small = [a.agent_id for a in agents if a.params.eps_m < 2.0 * r_g]
    if not small:
        return ()
    return (f"{source}: agents {_id_ranges(small)}: ε below 2·R_g = {2.0 * r_g:.3g} m: bodies "
            "that keep a separation may jam in clumps before they gather",)


def _id_ranges(ids: list[int]) -> str:
    ids = sorted(ids)
    return ",".join(map(str, ids)) if len(ids) <= 6 else f"{ids[0]}..{ids[-1]} ({len(ids)})"


def _radius_of(fields_: Mapping[str, Any], kind_radius: Mapping[str, float]) -> float:
    """An agent's body radius: its own ``radius``, else its kind's in [world.radius]."""
    if "radius" in fields_:
        return float(fields_["radius"])
    return float(kind_radius.get(fields_.get("kind", "single_integrator"), 0.0))


def _spread(rng: np.random.Generator, count: int, dim: int, box: tuple[float, float],
            apart_m: float, placed: list[np.ndarray], ctx: _Ctx) -> np.ndarray:
    """``count`` uniform positions in the box, each drawn again until it is at least
    ``apart_m`` from every position before it (deterministic for the seed)."""
    out: list[np.ndarray] = []
    others = [p for p in placed if len(p) == dim]
    for k in range(count):
        for _ in range(10_000):
            p = rng.uniform(box[0], box[1], size=dim)
            if all(float(np.linalg.norm(p - q)) >= apart_m for q in (*others, *out)):
                out.append(p)
                break
        else:
            raise ctx.error("box", f"cannot place agent {k} of {count} at least {apart_m:g} m "
                            "from the others (the bodies' size and gap): enlarge the box")
    return np.asarray(out).reshape(count, dim)


def _check_sized(agents: list[AgentSpec], dim: int, source: str) -> None:
    """Bodies with a size live in the plane and must not start in contact."""
    if dim > 2:
        raise ConfigError("dim", f"bodies with a size are judged in the plane: dim must be "
                          f"≤ 2, got {dim}", source)
    from rdv.math.metrics import contacts

    X = np.array([a.pose.position for a in agents], dtype=np.float64)
    c = contacts(X, np.array([a.radius_m for a in agents]))
    if c.pairs:
        i, j = c.pairs[0]
        raise ConfigError("agents", f"agents {agents[i].agent_id} and {agents[j].agent_id} "
                          f"start in contact (gap {c.gaps[0]:.3g} m)", source)


def _vehicle_spec(where: str, params: AgentParams, pose: InitialPose, dim: int,
                  origin: GeodeticPoint | None, fields_: dict[str, Any], source: str
                  ) -> VehicleSpec:
    """Check a fixed-wing agent against what its bridge can fly; its VehicleSpec."""
    if dim != 3:
        raise ConfigError("dim", f"{where} is fixed_wing: the scenario needs dim = 3 "
                          f"(x east, y north, z up), got {dim}", source)
    if origin is None:
        raise ConfigError("geodetic_origin", f"required: {where} is fixed_wing and the "
                          "swarm's local frame needs one geodetic origin", source)
    if not 1 <= params.agent_id <= 254:
        raise ConfigError(f"{where}.id", "a fixed_wing agent's id is its vehicle's MAVLink "
                          f"system id, 1..254; got {params.agent_id}", source)
    alt = origin.alt_m + pose.position[2]
    if not 30.0 <= alt <= 4000.0:
        raise ConfigError(f"{where}.position", f"altitude {alt:g} m MSL (origin + z) must be "
                          "in [30, 4000] m", source)
    cruise = KINDS[params.kind].control_params(dict(params.control)).cruise_mps
    try:
        return VehicleSpec(**{"airspeed_mps": cruise, **fields_})
    except ConfigError as err:
        raise ConfigError(f"{where}.{err.field}", str(err).split(": ", 1)[-1], source) from None


def _box(v: Any, f: str) -> tuple[float, float]:
    if isinstance(v, list):
        if len(v) != 2:
            raise ConfigError(f, f"must be a size or [lo, hi], got {v!r}")
        lo, hi = (field_float(x, f) for x in v)
    else:
        lo, hi = 0.0, field_float(v, f, min_value=0.0, min_exclusive=True)
    if not hi > lo:
        raise ConfigError(f, f"needs hi > lo, got {v!r}")
    return lo, hi
