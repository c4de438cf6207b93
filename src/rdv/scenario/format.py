"""The scenario format: each table's keys, the check of each value (which also gives its
JSON Schema) and what it means, and the readers that apply them to a parsed TOML document
(every error of a file collected, each naming the file and the dotted field).
:func:`rdv.scenario.loader.parse_scenario` reads a file with these tables, and
:func:`scenario_schema` renders them, so the schema cannot drift from what is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from rdv.comms.config import ConfigError, field_float, field_int, geodetic_origin
from rdv.comms.impairment import GilbertElliott, ImpairmentConfig
from rdv.comms.messages import MAX_ABS_POSITION_M, MAX_ABS_VELOCITY_MPS
from rdv.kinds import KINDS
from rdv.kinds.fixed_wing import VEHICLE_BACKENDS

__all__ = ["MAX_L", "ConfigErrors", "scenario_schema"]

MAX_L = 10_000        # the most priority neighbours an agent may have (and rdv sim's --L)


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
    "max_body_speed": _Field("max_body_speed_mps", _num(0.0, MAX_ABS_VELOCITY_MPS, lo_excl=True),
                             "no body moves faster than this on its agent's commands, m/s "
                             "(after its kind's own actuator limits; default 1e4, the fastest "
                             "a message carries, far above any honest command)"),
    "extent": _Field("extent_m", _num(0.0, MAX_ABS_POSITION_M, lo_excl=True),
                     "a body with a coordinate beyond ±extent has left the world and failed, "
                     "m (default 1e6)"),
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
    "L": _Field("L", _integer(1, MAX_L), "L, the number of priority neighbours"),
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
