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

__all__ = ["SCENARIO_DIR", "AgentSpec", "ConfigErrors", "Convergence", "Scenario",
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
    except UnicodeDecodeError as err:
        raise ConfigError("toml", f"not a TOML file: byte {err.start} is not UTF-8 text",
                          src) from None
    except OSError as err:
        raise ConfigError("scenario", f"cannot read ({err.strerror})", src) from None
    return parse_scenario(data, src, default_name=p.stem)


class _Errors:
    """Every error found in one file, so that all are reported at once."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.found: list[ConfigError] = []

    def add(self, field_: str, message: str) -> None:
        self.found.append(ConfigError(field_, message, self.source))

    def add_error(self, err: ConfigError, prefix: str = "") -> None:
        """Record ``err`` (raised by a check, without the file), its field under ``prefix``."""
        field_ = f"{prefix}.{err.field}" if prefix else err.field
        self.add(field_, str(err).split(": ", 1)[-1] if err.source is None else
                 str(err).split(f"{err.field}: ", 1)[-1])

    def raise_if_any(self) -> None:
        if len(self.found) == 1:
            raise self.found[0]
        if self.found:
            raise ConfigErrors(self.found)


class _Ctx:
    """Reads one TOML table, naming the file and dotted field in every error (collected in
    ``errors``; a bad value reads as its default, so the rest is still checked)."""

    def __init__(self, data: Any, where: str, errors: _Errors) -> None:
        self.where = where
        self.errors = errors
        self.ok = isinstance(data, dict)
        if not self.ok:
            errors.add(where or "scenario", "must be a table")
        self.data = data if self.ok else {}

    @property
    def source(self) -> str:
        return self.errors.source

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, message: str) -> None:
        self.errors.add(self.path(key), message)

    def only(self, allowed: Mapping[str, Any] | tuple[str, ...]) -> None:
        names = tuple(allowed)
        for k in self.data:
            if k not in names:
                self.error(k, f"unknown key (allowed: {', '.join(names)})")

    def require(self, *keys: str) -> bool:
        missing = [k for k in keys if k not in self.data]
        for k in missing:
            self.error(k, "required")
        return not missing

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, check: Callable[[Any, str], Any], default: Any = None) -> Any:
        if key not in self.data:
            return default
        try:
            return check(self.data[key], self.path(key))
        except ConfigError as err:
            self.errors.add_error(err)
            return default

    def read(self, table: Mapping[str, _Field]) -> dict[str, Any]:
        """The keys of ``table`` present here (and valid), by their attribute names."""
        out: dict[str, Any] = {}
        for key, f in table.items():
            if f.check is not None and key in self.data:
                value = self.get(key, f.check, _BAD)
                if value is not _BAD:
                    out[f.attr] = value
        return out

    def sub(self, key: str) -> _Ctx | None:
        if key not in self.data:
            return None
        return _Ctx(self.data[key], self.path(key), self.errors)


_BAD = object()


class ConfigErrors(ConfigError):
    """Several :class:`ConfigError` of one file: ``str()`` is one line per error,
    ``errors`` the list; ``field`` is the first one's."""

    def __init__(self, errors: list[ConfigError]) -> None:
        self.errors = tuple(errors)
        first = errors[0]
        super().__init__(first.field, "", first.source)
        self.args = ("\n".join(str(e) for e in errors),)

    def __str__(self) -> str:
        return self.args[0]


# --------------------------------------------------------------------------- the format
# Each key of each table: the attribute it sets, its check (which also gives its JSON
# Schema) and what it means. The loader reads the file with these tables, and
# :func:`scenario_schema` renders them, so the schema cannot drift from what is accepted.


@dataclass(frozen=True)
class _Check:
    """A value check ``fn(value, field) -> value`` and the JSON Schema of what it accepts."""

    fn: Callable[[Any, str], Any]
    schema: dict[str, Any]

    def __call__(self, value: Any, field_: str) -> Any:
        return self.fn(value, field_)


@dataclass(frozen=True)
class _Field:
    attr: str
    check: _Check | None          # None: read by the loader itself (a table, a vector)
    doc: str
    schema: dict[str, Any] | None = None   # for check None


_NUMBER = {"type": "number"}


def _num(lo: float | None = None, hi: float | None = None, lo_excl: bool = False) -> _Check:
    schema: dict[str, Any] = dict(_NUMBER)
    if lo is not None:
        schema["exclusiveMinimum" if lo_excl else "minimum"] = lo
    if hi is not None:
        schema["maximum"] = hi
    return _Check(lambda v, f: field_float(v, f, min_value=lo, max_value=hi,
                                           min_exclusive=lo_excl), schema)


def _integer(lo: int | None = None, hi: int | None = None) -> _Check:
    schema: dict[str, Any] = {"type": "integer"}
    if lo is not None:
        schema["minimum"] = lo
    if hi is not None:
        schema["maximum"] = hi
    return _Check(lambda v, f: field_int(v, f, min_value=lo, max_value=hi), schema)


def _choice(values: tuple[str, ...], what: str = "one of") -> _Check:
    def check(v: Any, f: str) -> str:
        if v not in values:
            raise ConfigError(f, f"must be {what} {', '.join(values)}, got {v!r}")
        return v
    return _Check(check, {"enum": list(values)})


def _string_fn(v: Any, f: str) -> str:
    if not isinstance(v, str):
        raise ConfigError(f, f"must be a string, got {v!r}")
    return v


_string = _Check(_string_fn, {"type": "string"})


def _kind_fn(v: Any, f: str) -> str:
    if v not in KINDS:
        raise ConfigError(f, f"unknown kind {v!r}; known: {', '.join(sorted(KINDS))}")
    return v


_kind = _Check(_kind_fn, {"enum": sorted(KINDS)})


def _vector(dim: int) -> _Check:
    def check(v: Any, f: str) -> tuple[float, ...]:
        if not isinstance(v, list) or len(v) != dim:
            raise ConfigError(f, f"must be a list of {dim} numbers (dim = {dim}), got {v!r}")
        return tuple(field_float(x, f, min_value=-MAX_ABS_POSITION_M,
                                 max_value=MAX_ABS_POSITION_M) for x in v)
    return _Check(check, {"type": "array", "minItems": 1, "maxItems": 3, "items": {
        "type": "number", "minimum": -MAX_ABS_POSITION_M, "maximum": MAX_ABS_POSITION_M}})


def _gains_fn(v: Any, f: str) -> tuple[float, ...]:
    vals = v if isinstance(v, list) else [v]
    if not vals:
        raise ConfigError(f, "must be a number or a non-empty list")
    return tuple(field_float(x, f, min_value=0.0, min_exclusive=True) for x in vals)


_POSITIVE = {"type": "number", "exclusiveMinimum": 0}
_gains = _Check(_gains_fn, {"oneOf": [_POSITIVE, {"type": "array", "minItems": 1,
                                                  "items": _POSITIVE}]})


def _box_fn(v: Any, f: str) -> tuple[float, float]:
    if isinstance(v, list):
        if len(v) != 2:
            raise ConfigError(f, f"must be a size or [lo, hi], got {v!r}")
        lo, hi = (field_float(x, f) for x in v)
    else:
        lo, hi = 0.0, field_float(v, f, min_value=0.0, min_exclusive=True)
    if not hi > lo:
        raise ConfigError(f, f"needs hi > lo, got {v!r}")
    return lo, hi


_box = _Check(_box_fn, {"oneOf": [_POSITIVE, {"type": "array", "minItems": 2, "maxItems": 2,
                                              "items": _NUMBER}]})
_origin = _Check(geodetic_origin, {"type": "array", "minItems": 2, "maxItems": 3,
                                   "items": _NUMBER})
_TABLE = {"type": "object"}
_RATE = _num(0.0, 10_000.0, lo_excl=True)
_PROB = _num(0.0, 1.0)
_SEED = _integer(0, 2**63 - 1)
_ID = _integer(0, 2**31 - 1)
_RADIUS = _num(0.0, 1e4)

_TOP = {
    "name": _Field("name", _string, "the scenario's name (default: the file's stem)"),
    "description": _Field("description", _string, "one line on what it shows"),
    "dim": _Field("dim", _integer(1, 3), "M, the dimension of the space (default 2)"),
    "geodetic_origin": _Field("geodetic_origin", _origin,
                              "[lat°, lon°(, alt m)]: the swarm's one local ENU frame "
                              "(required with fixed_wing agents)"),
    "world": _Field("world", None, "the world process's rules", _TABLE),
    "convergence": _Field("convergence", None, "when the swarm has met", _TABLE),
    "agent_defaults": _Field("agent_defaults", None, "every agent's keys unless it says "
                             "otherwise", _TABLE),
    "impairment": _Field("impairment", None, "every agent's receive path", _TABLE),
    "separation": _Field("separation", None, "the agents keep their bodies apart "
                         "(rdv.math.separation)", _TABLE),
    "agents": _Field("agents", None, "explicit agents ([[agents]])", {"type": "array"}),
    "random_agents": _Field("random_agents", None, "generated agents, after the explicit "
                            "ones", _TABLE),
}
_WORLD = {
    "dt": _Field("dt_s", _num(0.0, 10.0, lo_excl=True), "integration step, sim s"),
    "speed": _Field("speed", _num(0.0, 1e6), "sim s per wall s for rdv up (0: lockstep, "
                    "as fast as the agents answer)"),
    "odom_rate": _Field("odom_rate_hz", _RATE, "odometry per sim second, Hz (more when "
                        "agents ask)"),
    "metrics_rate": _Field("metrics_rate_hz", _RATE, "metrics per sim second, Hz"),
    "clock_rate": _Field("clock_rate_hz", _RATE, "sim clock messages per sim second, Hz"),
    "command_timeout": _Field("command_timeout_s", _num(0.0, lo_excl=True),
                              "failsafe: a body's command is zero when its latest is older, "
                              "sim s"),
    "lockstep_deadline": _Field("lockstep_deadline_wall_s", _num(0.0, lo_excl=True),
                                "lockstep: wall s to wait for one agent's command"),
    "start_timeout": _Field("start_timeout_wall_s", _num(0.0),
                            "wall s to wait for the agents to join"),
    "bodies": _Field("body_params", None, "per-kind body parameters, [world.bodies.<kind>]",
                     {"type": "object", "propertyNames": {"enum": sorted(KINDS)},
                      "additionalProperties": _TABLE}),
    "radius": _Field("radius", None, "body radius per kind, m (none: the paper's point "
                     "model), [world.radius]",
                     {"type": "object", "propertyNames": {"enum": sorted(KINDS)},
                      "additionalProperties": _RADIUS.schema}),
}
_CONVERGENCE = {
    "delta": _Field("delta_m", _num(0.0, lo_excl=True), "δ: converged when the swarm's "
                    "diameter is ≤ δ, m ..."),
    "hold": _Field("hold_s", _num(0.0), "... for this long, sim s"),
    "timeout": _Field("timeout_s", _num(0.0, lo_excl=True), "give up after this, sim s "
                      "(rdv up --timeout overrides)"),
    "eps": _Field("eps_m", _num(0.0), "ε for d_xm, m (default: the agents' ε if shared, "
                  "else the smallest)"),
    "gather_radius": _Field("gather_radius_m", _num(0.0, lo_excl=True), "R_g, for bodies "
                            "with a size: gathered when every body is within R_g of one "
                            "centre, m (default: rdv.math.metrics.gathering_radius_m)"),
}
_SEPARATION = {
    "gap": _Field("gap_m", _RADIUS, "s, the gap between bodies, m: each agent keeps "
                  "D = 2·(largest radius) + s to every agent it hears"),
    "rate": _Field("rate_per_s", _num(0.0, 1e3, lo_excl=True), "γ, the barrier rate, 1/s "
                   "(γ / control_rate < 1)"),
}
_GILBERT_ELLIOTT = {
    "p_gb": _Field("p_gb", _PROB, "P(good → bad) per beacon (required)"),
    "p_bg": _Field("p_bg", _PROB, "P(bad → good) per beacon (required)"),
    "loss_good": _Field("loss_good", _PROB, "loss probability in the good state"),
    "loss_bad": _Field("loss_bad", _PROB, "loss probability in the bad state"),
}
_IMPAIRMENT = {
    "loss": _Field("loss", _PROB, "probability that a beacon is lost"),
    "delay": _Field("delay_s", _num(0.0, 1e6), "added delay, sim s"),
    "jitter": _Field("jitter_s", _num(0.0, 1e6), "uniform jitter on the delay, sim s"),
    "range": _Field("range_m", _num(0.0, lo_excl=True), "beacons reach this far, m "
                    "(omit for unlimited)"),
    "seed": _Field("seed", _SEED, "the loss draws' seed"),
    "gilbert_elliott": _Field("ge", None, "bursty loss (a two-state Markov chain)", _TABLE),
}
_AGENT = {
    "kind": _Field("kind", _kind, "the agent's kind (rdv/kinds/)"),
    "eps": _Field("eps_m", _num(0.0), "ε, the priority zone's radius, m (eq. 3)"),
    "L": _Field("L", _integer(1, 10_000), "L, the number of priority neighbours"),
    "gains": _Field("gains", _gains, "a_ij of eq. 4, 1/s: one, or one per rank 1..L"),
    "rate": _Field("rate_hz", _num(0.0, 1000.0, lo_excl=True), "beacon rate, Hz"),
    "control_rate": _Field("control_rate_hz", _num(0.0, 1000.0, lo_excl=True),
                           "guidance and command rate, Hz (≥ rate; default: rate)"),
    "stale": _Field("stale_s", _num(0.0, lo_excl=True), "a neighbour is dropped when its "
                    "beacon is older than this, sim s"),
    "control": _Field("control", None, "the kind's controller parameters", _TABLE),
    "radius": _Field("radius", _RADIUS, "the body's radius, m (overrides [world.radius])"),
}
_VEHICLE = {
    "aircraft": _Field("aircraft", _string, "fixed_wing: the JSBSim model (default c172x)"),
    "airspeed": _Field("airspeed_mps", _num(10.0, 150.0), "fixed_wing: start true airspeed, "
                       "m/s (default: the control's cruise_mps)"),
    "backend": _Field("backend", _choice(VEHICLE_BACKENDS), "fixed_wing: the flight model"),
}
_ENTRY = {                        # an [[agents]] entry's own keys (and _AGENT's, _VEHICLE's)
    "id": _Field("id", _ID, "the agent's id (required; fixed_wing: its MAVLink system id, "
                 "1..254)"),
    "position": _Field("position", None, "start position, m: M numbers (fixed_wing: z is "
                       "the altitude above the origin; required)", _vector(3).schema),
    "heading": _Field("heading", _num(-2 * math.pi, 2 * math.pi), "start heading, rad "
                      "(ENU: counter-clockwise from east)"),
    "velocity": _Field("velocity", None, "start velocity, m/s: M numbers",
                       _vector(3).schema),
    "join_at": _Field("join_at_s", _num(0.0), "sim s; rdv up starts it then (a late join)"),
}
_AGENT_ENTRY = {**_ENTRY, **_AGENT, **_VEHICLE}
_RANDOM_AGENTS = {
    "count": _Field("count", _integer(1, 100_000), "how many (required)"),
    "box": _Field("box", _box, "uniform in [0, box]^M, or [lo, hi]^M, m (default 30)"),
    "seed": _Field("seed", _SEED, "their positions' seed"),
    "first_id": _Field("first_id", _ID, "the first one's id, then consecutive"),
}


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


def _impairment(ctx: _Ctx | None) -> ImpairmentConfig:
    if ctx is None:
        return ImpairmentConfig()
    ctx.only(_IMPAIRMENT)
    ge = None
    gctx = ctx.sub("gilbert_elliott")
    if gctx is not None:
        gctx.only(_GILBERT_ELLIOTT)
        ge_fields = gctx.read(_GILBERT_ELLIOTT)
        if gctx.require("p_gb", "p_bg") and {"p_gb", "p_bg"} <= set(ge_fields):
            try:
                ge = GilbertElliott(**ge_fields)
            except ConfigError as err:
                gctx.errors.add_error(err, gctx.where)
    try:
        return ImpairmentConfig(**ctx.read(_IMPAIRMENT), ge=ge)
    except ConfigError as err:
        ctx.errors.add_error(err, ctx.where)
        return ImpairmentConfig()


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


def parse_scenario(data: Mapping[str, Any], source: str, default_name: str = "scenario"
                   ) -> Scenario:
    """Validate a parsed TOML document (see the module docstring for the format). Every
    error is reported: :class:`ConfigErrors`, one line each, when there are several."""
    errors = _Errors(source)
    top = _Ctx(dict(data), "", errors)
    top.only(_TOP)
    head = top.read(_TOP)
    origin = head.get("geodetic_origin")
    name = head.get("name", default_name)
    dim = head.get("dim", 2)
    wctx = top.sub("world")
    world = _world(wctx)
    kind_radius: dict[str, float] = {}
    rctx_w = wctx.sub("radius") if wctx is not None else None
    if rctx_w is not None:
        for kind in rctx_w.data:
            if rctx_w.get(kind, lambda _v, f, k=kind: _kind_fn(k, f), _BAD) is _BAD:
                continue
            if (r := rctx_w.get(kind, _RADIUS, _BAD)) is not _BAD:
                kind_radius[kind] = r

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

    raw: list[tuple[str, dict[str, Any], InitialPose, float]] = []
    vehicle_fields: dict[str, dict[str, Any]] = {}
    agents_data = data.get("agents", [])
    if not isinstance(agents_data, list):
        errors.add("agents", "must be an array of tables ([[agents]])")
        agents_data = []
    seen: dict[int, str] = {}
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

    rctx = top.sub("random_agents")
    if rctx is not None and rctx.ok:
        rctx.only(_RANDOM_AGENTS)
        vals = rctx.read(_RANDOM_AGENTS)
        if rctx.require("count") and "count" in vals:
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
                        raw.append((f"random_agents[{k}]", {**defaults, "agent_id": agent_id},
                                InitialPose(position=tuple(pos[k].tolist())), 0.0))
    if not raw and not errors.found:
        errors.add("agents", "the scenario has no agents ([[agents]] or [random_agents])")

    radius = {where: _radius_of(f, kind_radius) for where, f, _, _ in raw}
    keep = None
    if separation is not None and radius:
        keep = keep_distance_m(list(radius.values()), separation.gap_m)
        if keep <= 0.0:
            errors.add("separation.gap", "with no body radius the gap must be > 0")
            keep = None
    agents = []
    reported: set[str] = set()        # said once for all random agents, not per agent
    for where, fields_, pose, join_at in raw:
        fields_ = {k: v for k, v in fields_.items() if k != "radius"}
        if keep is not None and separation is not None:
            fields_.update(keep_m=keep, keep_rate_per_s=separation.rate_per_s)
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
                vehicle = _vehicle_spec(where, params, pose, dim, origin,
                                        vehicle_fields.get(where, vehicle_defaults), source)
            except ConfigError as err:
                if err.field not in reported:
                    errors.add_error(err)
                    reported.add(err.field)
                continue
        agents.append(AgentSpec(params=params, pose=pose, join_at_s=join_at, vehicle=vehicle,
                                radius_m=radius[where]))
    if agents and (keep is not None or any(radius.values())):
        try:
            _check_sized(agents, dim, source)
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
    errors.raise_if_any()
    return Scenario(name=name, source=source, dim=dim, agents=tuple(agents), world=world,
                    convergence=conv, impairment=impairment,
                    description=head.get("description", ""), geodetic_origin=origin,
                    warnings=(*_stale_warnings(agents, source), *_L_warnings(agents, source),
                              *_gather_warnings(agents, keep, conv, source)),
                    separation=separation)


def scenario_schema() -> dict[str, Any]:
    """The scenario format as a JSON Schema (draft 2020-12), rendered from the tables the
    loader reads with: keys, types, bounds and what each means. What a schema cannot say
    (a vector's length is ``dim``, ids are unique, a kind's ``control`` keys) the loader
    still checks."""
    def obj(table: Mapping[str, _Field], required: tuple[str, ...] = (),
            sub: Mapping[str, dict[str, Any]] | None = None) -> dict[str, Any]:
        props = {}
        for key, f in table.items():
            schema = dict((sub or {}).get(key) or (f.check.schema if f.check is not None
                                                    else f.schema or {}))
            props[key] = {"description": f.doc, **schema}
        out: dict[str, Any] = {"type": "object", "additionalProperties": False,
                               "properties": props}
        if required:
            out["required"] = list(required)
        return out

    agent = obj(_AGENT_ENTRY, ("id", "position"))
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://github.com/nn-rendezvous/rdv/docs/scenario.schema.json",
        "title": "rdv scenario",
        "description": "A swarm for rdv up and rdv sim --scenario (TOML; rdv scenario check "
                       "FILE validates one). Units: m, s, Hz, rad.",
        **obj(_TOP, sub={
            "world": obj(_WORLD),
            "convergence": obj(_CONVERGENCE),
            "agent_defaults": obj({**_AGENT, **_VEHICLE}),
            "impairment": obj(_IMPAIRMENT, sub={
                "gilbert_elliott": obj(_GILBERT_ELLIOTT, ("p_gb", "p_bg"))}),
            "agents": {"type": "array", "items": agent},
            "random_agents": obj(_RANDOM_AGENTS, ("count",)),
            "separation": obj(_SEPARATION),
        }),
    }


def _stale_warnings(agents: list[AgentSpec], source: str) -> tuple[str, ...]:
    """One line per distinct way the agents' stale times cannot carry the impairment."""
    by_text: dict[str, list[int]] = {}
    for a in agents:
        p = a.params
        text = stale_time_warning(p.stale_s, p.beacon_period_s, p.impairment)
        if text is not None:
            by_text.setdefault(text, []).append(a.agent_id)
    return tuple(f"{source}: agents {_id_ranges(ids)}: {text}" for text, ids in by_text.items())


def _L_warnings(agents: list[AgentSpec], source: str) -> tuple[str, ...]:
    """Agents whose L ≥ N: each then follows all N − 1 others (eq. 2, all-to-all)."""
    n = len(agents)
    many = [a.agent_id for a in agents if a.params.L >= n]
    if not many:
        return ()
    return (f"{source}: agents {_id_ranges(many)}: L ≥ N = {n}: each follows all the "
            f"{n - 1} others (the conventional all-to-all protocol); L is in effect {n - 1}",)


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
            apart_m: float, placed: list[np.ndarray], ctx: _Ctx) -> np.ndarray | None:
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
            ctx.error("box", f"cannot place agent {k} of {count} at least {apart_m:g} m "
                      "from the others (the bodies' size and gap): enlarge the box")
            return None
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
