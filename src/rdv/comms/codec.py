"""msgpack encoding of :mod:`rdv.comms.messages`, with strict validation both ways.

Wire format: one msgpack map per message, ``{"T": <type>, "v": <version>, <field>: ...}``
with the dataclass field names as keys. Vectors are arrays of floats; a nested
impairment is a map. Never pickle.

:func:`decode` accepts only exactly the expected type and version, exactly the known
fields, finite numbers within the ``MAX_*`` limits of :mod:`rdv.comms.messages`, and
payloads up to MAX_PAYLOAD bytes. Anything else raises :class:`DecodeError`, whose
``reason`` is one of DECODE_REASONS. :func:`encode` runs the same checks on the way out
(raising :class:`EncodeError`), so no process ever publishes what its peers would reject.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import fields
from typing import Any, TypeVar

import msgpack

from rdv.comms import messages as m
from rdv.comms.impairment import GilbertElliott, ImpairmentConfig, ImpairmentUpdate

__all__ = ["DECODE_REASONS", "MAX_PAYLOAD", "DecodeError", "EncodeError", "decode",
           "decode_any", "encode"]

MAX_PAYLOAD = 4 * 1024 * 1024
DECODE_REASONS = ("malformed", "type", "version", "field", "nonfinite", "absurd")

T = TypeVar("T")


class DecodeError(ValueError):
    """A payload that is not a valid message. ``reason`` ∈ DECODE_REASONS."""

    def __init__(self, reason: str, detail: str, field: str | None = None) -> None:
        self.reason = reason
        self.field = field
        self.detail = detail
        super().__init__(f"{reason}: {field + ': ' if field else ''}{detail}")


class EncodeError(ValueError):
    """A message whose values cannot go on the wire (same rules as decoding)."""


Validator = Callable[[Any, str], Any]

_KIND_RE = re.compile(r"^[a-z][a-z0-9_]{0,31}$")


def _err(reason: str, field: str, detail: str) -> DecodeError:
    return DecodeError(reason, detail, field)


# The validators are on the hot path (every beacon): exact type checks, and one chained
# comparison that also fails for NaN and ±inf; the reason is worked out only on failure.


def _int(lo: int, hi: int) -> Validator:
    def check(v: Any, f: str) -> int:
        if type(v) is not int:
            raise _err("field", f, f"must be an integer, got {type(v).__name__}")
        if not lo <= v <= hi:
            raise _err("absurd", f, f"{v} outside [{lo}, {hi}]")
        return v
    return check


def _bad_float(v: Any, f: str, lo: float, hi: float) -> DecodeError:
    if type(v) not in (int, float):
        return _err("field", f, f"must be a number, got {type(v).__name__}")
    if not math.isfinite(v):
        return _err("nonfinite", f, f"{float(v)!r}")
    return _err("absurd", f, f"{float(v)!r} outside [{lo:g}, {hi:g}]")


def _float(lo: float, hi: float) -> Validator:
    def check(v: Any, f: str) -> float:
        t = type(v)
        if t is float:
            if lo <= v <= hi:
                return v
        elif t is int and lo <= v <= hi:
            return float(v)
        raise _bad_float(v, f, lo, hi)
    return check


def _optional(inner: Validator) -> Validator:
    def check(v: Any, f: str) -> Any:
        return None if v is None else inner(v, f)
    return check


def _bool(v: Any, f: str) -> bool:
    if type(v) is not bool:
        raise _err("field", f, f"must be a boolean, got {type(v).__name__}")
    return v


_KINDS_SEEN: set[str] = set()


def _kind(v: Any, f: str) -> str:
    if v in _KINDS_SEEN:
        return v
    if type(v) is not str or not _KIND_RE.match(v):
        raise _err("field", f, f"must be a kind name matching {_KIND_RE.pattern}, got {v!r:.80}")
    if len(_KINDS_SEEN) < 64:
        _KINDS_SEEN.add(v)
    return v


def _vector(abs_max: float, min_len: int = 1, max_len: int = m.MAX_DIM) -> Validator:
    lo, hi = -abs_max, abs_max

    def check(v: Any, f: str) -> tuple[float, ...]:
        if type(v) not in (list, tuple):
            raise _err("field", f, f"must be an array, got {type(v).__name__}")
        if not min_len <= len(v) <= max_len:
            raise _err("absurd", f, f"length {len(v)} outside [{min_len}, {max_len}]")
        out = []
        for x in v:
            t = type(x)
            if t is float:
                if lo <= x <= hi:
                    out.append(x)
                    continue
            elif t is int and lo <= x <= hi:
                out.append(float(x))
                continue
            raise _bad_float(x, f, lo, hi)
        return tuple(out)
    return check


def _ids(v: Any, f: str) -> tuple[int, ...]:
    if not isinstance(v, list | tuple):
        raise _err("field", f, f"must be an array, got {type(v).__name__}")
    if len(v) > m.MAX_IDS:
        raise _err("absurd", f, f"{len(v)} ids (max {m.MAX_IDS})")
    elem = _AGENT_ID
    return tuple(elem(x, f) for x in v)


def _matrix(v: Any, f: str) -> tuple[tuple[float, ...], ...]:
    if not isinstance(v, list | tuple):
        raise _err("field", f, f"must be an array, got {type(v).__name__}")
    if len(v) > m.MAX_IDS:
        raise _err("absurd", f, f"{len(v)} rows (max {m.MAX_IDS})")
    rows = tuple(_POSITION(row, f) for row in v)
    if rows and len({len(r) for r in rows}) != 1:
        raise _err("field", f, "rows of different lengths")
    return rows


def _floats(abs_max: float) -> Validator:
    return _vector(abs_max, 0, m.MAX_IDS)


def _ge(v: Any, f: str) -> GilbertElliott | None:
    if v is None:
        return None
    vals = _vector(1.0, 4, 4)(v, f)
    try:
        return GilbertElliott(*vals)
    except ValueError as err:
        raise _err("absurd", f, str(err)) from None


def _map(v: Any, f: str, keys: tuple[str, ...]) -> dict:
    if not isinstance(v, dict):
        raise _err("field", f, f"must be a map, got {type(v).__name__}")
    if set(v) != set(keys):
        raise _err("field", f, f"keys {sorted(map(str, v))} != {sorted(keys)}")
    return v


_IMP_KEYS = ("loss", "ge", "delay", "jitter", "range", "seed")
_UPD_KEYS = ("loss", "ge", "ge_off", "delay", "jitter", "range", "range_off")
_PROB = _float(0.0, 1.0)
_DURATION = _float(0.0, m.MAX_TIME_S)
_RANGE = _float(0.0, m.MAX_ABS_POSITION_M * 10)


def _impairment(v: Any, f: str) -> ImpairmentConfig:
    d = _map(v, f, _IMP_KEYS)
    rng = _optional(_RANGE)(d["range"], f + ".range")
    try:
        return ImpairmentConfig(loss=_PROB(d["loss"], f + ".loss"), ge=_ge(d["ge"], f + ".ge"),
                                delay_s=_DURATION(d["delay"], f + ".delay"),
                                jitter_s=_DURATION(d["jitter"], f + ".jitter"),
                                range_m=math.inf if rng is None else rng,
                                seed=_int(0, 2**64 - 1)(d["seed"], f + ".seed"))
    except ValueError as err:
        if isinstance(err, DecodeError):
            raise
        raise _err("absurd", f, str(err)) from None


def _impairment_out(c: ImpairmentConfig) -> dict:
    return {"loss": c.loss, "ge": None if c.ge is None else list(c.ge.as_tuple()),
            "delay": c.delay_s, "jitter": c.jitter_s,
            "range": None if math.isinf(c.range_m) else c.range_m, "seed": c.seed}


def _update(v: Any, f: str) -> ImpairmentUpdate:
    d = _map(v, f, _UPD_KEYS)
    try:
        return ImpairmentUpdate(loss=_optional(_PROB)(d["loss"], f + ".loss"),
                                ge=_ge(d["ge"], f + ".ge"),
                                ge_off=_bool(d["ge_off"], f + ".ge_off"),
                                delay_s=_optional(_DURATION)(d["delay"], f + ".delay"),
                                jitter_s=_optional(_DURATION)(d["jitter"], f + ".jitter"),
                                range_m=_optional(_RANGE)(d["range"], f + ".range"),
                                range_off=_bool(d["range_off"], f + ".range_off"))
    except ValueError as err:
        if isinstance(err, DecodeError):
            raise
        raise _err("absurd", f, str(err)) from None


def _update_out(u: ImpairmentUpdate) -> dict:
    return {"loss": u.loss, "ge": None if u.ge is None else list(u.ge.as_tuple()),
            "ge_off": u.ge_off, "delay": u.delay_s, "jitter": u.jitter_s,
            "range": u.range_m, "range_off": u.range_off}


_AGENT_ID = _int(0, 2**31 - 1)
_SRC = _int(m.TOOL_ID, 2**31 - 1)
_SEQ = _int(0, 2**63 - 1)
_TIME = _float(0.0, m.MAX_TIME_S)
_POSITION = _vector(m.MAX_ABS_POSITION_M)
_VELOCITY = _vector(m.MAX_ABS_VELOCITY_MPS)
_HEADING = _optional(_float(-2.0 * math.pi, 2.0 * math.pi))
_COMMAND = _vector(m.MAX_ABS_COMMAND, 1, m.MAX_AUX)
_AUX = _vector(m.MAX_ABS_COMMAND, 0, m.MAX_AUX)
_COUNT = _int(0, 2**63 - 1)
_WALL = _int(0, 2**63 - 1)
_LATENCY = _optional(_float(0.0, 1e9))

_HEADER: dict[str, Validator] = {"src": _SRC, "seq": _SEQ, "t": _TIME}

# Per message type: field name -> (decode validator, encode converter or None).
_SCHEMAS: dict[type, dict[str, Validator]] = {
    m.Beacon: {"kind": _kind, "position": _POSITION, "velocity": _VELOCITY,
               "heading": _HEADING, "wall_ns": _WALL},
    m.Command: {"kind": _kind, "u": _COMMAND, "next_t": _TIME},
    m.Odometry: {"body": _AGENT_ID, "kind": _kind, "position": _POSITION,
                 "velocity": _VELOCITY, "heading": _HEADING, "aux": _AUX},
    m.Links: {"neighbours": _ids, "guidance": _vector(m.MAX_ABS_VELOCITY_MPS * 1e3)},
    m.AgentStatus: {"kind": _kind, "sent": _COUNT, "received": _COUNT,
                    "dropped_loss": _COUNT, "dropped_range": _COUNT, "rejected": _COUNT,
                    "outdated": _COUNT, "expired": _COUNT, "missed_beacons": _COUNT,
                    "missed_odometry": _COUNT,
                    "table": _ids, "neighbours": _ids,
                    "latency_p50_ms": _LATENCY, "latency_p99_ms": _LATENCY,
                    "impairment": _impairment, "netem_nonce": _int(0, 2**63 - 1),
                    "final": _bool},
    m.Clock: {"tick": _int(0, 2**62), "dt": _float(1e-9, 1e3), "speed": _float(0.0, 1e6),
              "rate": _float(0.0, 1e9), "wall_ns": _WALL},
    m.Metrics: {"alive": _COUNT, "ids": _ids, "positions": _matrix,
                "travelled": _floats(m.MAX_ABS_POSITION_M * 1e3),
                "diameter": _float(0.0, m.MAX_ABS_POSITION_M * 10),
                "dxm": _float(0.0, m.MAX_ABS_POSITION_M * 10), "eps": _float(0.0, 1e9)},
    m.Netem: {"nonce": _int(0, 2**63 - 1), "target": _optional(_AGENT_ID), "reset": _bool,
              "update": _update},
    m.VehicleStatus: {"interface": _kind, "mode": _kind, "commands_sent": _COUNT,
                      "command_rate_hz": _float(0.0, 1e6), "expected_rate_hz": _float(0.0, 1e6),
                      "refused": _COUNT, "failsafe_entries": _COUNT, "silences": _COUNT,
                      "final": _bool},
}
_ENCODERS: dict[str, Callable[[Any], Any]] = {"impairment": _impairment_out,
                                              "update": _update_out}

for _cls, _schema in _SCHEMAS.items():
    _names = [f.name for f in fields(_cls)]
    assert _names == [*_HEADER, *_schema], (_cls, _names)   # schema mirrors the dataclass
_BY_TYPE = {cls.TYPE: cls for cls in _SCHEMAS}
_CHECKS = {cls: (*_HEADER.items(), *schema.items()) for cls, schema in _SCHEMAS.items()}
_EXPECTED = {cls: frozenset({"T", "v", *_HEADER, *schema}) for cls, schema in _SCHEMAS.items()}


def _check_fields(cls: type, d: dict) -> dict[str, Any]:
    expected = _EXPECTED[cls]
    if d.keys() != expected:
        missing = sorted(expected - set(d))
        unknown = sorted(str(k) for k in set(d) - expected)
        raise DecodeError("field", f"missing {missing}, unknown {str(unknown)[:200]}")
    out = {name: check(d[name], name) for name, check in _CHECKS[cls]}
    if cls is m.Metrics:
        n = len(out["ids"])
        if len(out["positions"]) != n or len(out["travelled"]) != n:
            raise DecodeError("field", "ids, positions and travelled differ in length")
    if cls in (m.Beacon, m.Odometry) and len(out["position"]) != len(out["velocity"]):
        raise DecodeError("field", "position and velocity differ in dimension")
    return out


def _unpack(payload: bytes) -> dict:
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise DecodeError("malformed", f"payload is {type(payload).__name__}, not bytes")
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError("malformed", f"payload of {len(payload)} bytes (max {MAX_PAYLOAD})")
    try:
        d = msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=True)
    except Exception as err:  # msgpack raises several types for garbage
        raise DecodeError("malformed", f"not msgpack ({type(err).__name__})") from None
    if not isinstance(d, dict):
        raise DecodeError("malformed", f"not a map (a {type(d).__name__})")
    return d


def _header(d: dict) -> type:
    tag = d.get("T")
    cls = _BY_TYPE.get(tag) if isinstance(tag, str) else None
    if cls is None:
        raise DecodeError("type", f"unknown message type {tag!r}")
    version = d.get("v")
    if isinstance(version, bool) or version != cls.VERSION:
        raise DecodeError("version", f"{cls.TYPE} schema version {version!r} "
                          f"(this build speaks {cls.VERSION})")
    return cls


def decode(payload: bytes, expected: type[T]) -> T:
    """Decode and validate one message of type ``expected``, or raise DecodeError."""
    d = _unpack(payload)
    cls = _header(d)
    if cls is not expected:
        raise DecodeError("type", f"expected {expected.TYPE}, got {cls.TYPE}")  # type: ignore[attr-defined]
    return cls(**_check_fields(cls, d))


def decode_any(payload: bytes) -> m.Message:
    """Decode and validate a message of any known type, or raise DecodeError."""
    d = _unpack(payload)
    cls = _header(d)
    return cls(**_check_fields(cls, d))


def encode(msg: m.Message) -> bytes:
    """Validate and pack one message (EncodeError if a value would be rejected)."""
    cls = type(msg)
    schema = _SCHEMAS.get(cls)
    if schema is None:
        raise EncodeError(f"not a message type: {cls.__name__}")
    d: dict[str, Any] = {"T": cls.TYPE, "v": cls.VERSION}
    for name in (*_HEADER, *schema):
        value = getattr(msg, name)
        enc = _ENCODERS.get(name)
        d[name] = enc(value) if enc is not None else _plain(value)
    try:
        _check_fields(cls, d)
    except DecodeError as err:
        raise EncodeError(f"{cls.TYPE}: {err}") from None
    return msgpack.packb(d, use_bin_type=True)


def _plain(value: Any) -> Any:
    """numpy scalars and arrays to plain Python values (tuples/lists of floats/ints)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, bool | int | float | str):
        return _plain(value.tolist())
    if isinstance(value, float):
        return float(value)
    if isinstance(value, int) and not isinstance(value, bool):
        return int(value)
    return value
