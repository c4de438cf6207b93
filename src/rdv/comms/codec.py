"""msgpack encoding of :mod:`rdv.comms.messages`, typed and validated by msgspec.

Wire format: one msgpack map per message, ``{"T": "<type>/<version>", <field>: ...}``
with the message's field names as keys (msgspec's tagged structs: ``"beacon/2"``).
Vectors are arrays of floats; a nested impairment or rejection count is a map of its
fields. Never pickle.

:func:`decode` accepts only exactly the expected type at this build's version, exactly
its fields, values within the limits the message types declare (finite numbers, ranges,
lengths, the kind-name pattern; :mod:`rdv.comms.messages`), consistent dimensions, and
payloads up to MAX_PAYLOAD bytes. Anything else raises :class:`DecodeError`, whose
``reason`` is one of DECODE_REASONS: whatever the bytes, *no other exception* leaves
:func:`decode` (msgspec's errors, a RecursionError from deeply nested input or a
MemoryError are all wrapped). The reason of a refusal is worked out only on that (rare)
path: a message of another build's schema version is ``version``, of another type
``type``, bytes that are not one msgpack map ``malformed``, a wrong or missing field or a
wrong type ``field``, NaN/±inf ``nonfinite`` and a value out of range ``absurd``.

:func:`encode` runs the same checks on the way out (it decodes what it encoded, raising
:class:`EncodeError`), so no process ever publishes what its peers would reject.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any, TypeVar

import msgspec

from rdv.comms import messages as m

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


_TYPES: dict[str, type] = {cls.TYPE: cls for cls in m.MESSAGE_TYPES}
for _cls in m.MESSAGE_TYPES:     # the wire tag is the type and its schema version
    assert _cls.__struct_config__.tag == f"{_cls.TYPE}/{_cls.VERSION}", _cls
_DECODER = msgspec.msgpack.Decoder(m.Message)
_RAW = msgspec.msgpack.Decoder()


def _enc_hook(obj: Any) -> Any:
    """numpy scalars and arrays as plain Python numbers and lists."""
    tolist = getattr(obj, "tolist", None)
    if tolist is None:
        raise NotImplementedError(f"cannot encode a {type(obj).__name__}")
    return tolist()


_ENCODER = msgspec.msgpack.Encoder(enc_hook=_enc_hook)


# -------------------------------------------------------------------- cross-field rules


def _same_dimension(msg: Any) -> None:
    if len(msg.position) != len(msg.velocity):
        raise DecodeError("field", "position and velocity differ in dimension")


def _metrics_shape(msg: m.Metrics) -> None:
    n = len(msg.ids)
    if len(msg.positions) != n or len(msg.travelled) != n:
        raise DecodeError("field", "ids, positions and travelled differ in length")
    if msg.positions and len({len(p) for p in msg.positions}) != 1:
        raise DecodeError("field", "rows of different lengths", "positions")
    if len(msg.new_contacts) % 2:
        raise DecodeError("field", "must hold pairs of ids", "new_contacts")


_CHECKS: dict[type, Callable[[Any], None]] = {m.Beacon: _same_dimension,
                                              m.Odometry: _same_dimension,
                                              m.Metrics: _metrics_shape}


# -------------------------------------------------------------------- decoding


def decode(payload: bytes, expected: type[T]) -> T:
    """Decode and validate one message of type ``expected``, or raise DecodeError."""
    msg = _decode(payload, expected)
    if type(msg) is not expected:
        raise DecodeError("type", f"expected {expected.TYPE}, got {msg.TYPE}")  # type: ignore[attr-defined]
    return msg  # type: ignore[return-value]


def decode_any(payload: bytes) -> m.Message:
    """Decode and validate a message of any known type, or raise DecodeError."""
    return _decode(payload, None)


def _decode(payload: Any, expected: type | None) -> Any:
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise DecodeError("malformed", f"payload is {type(payload).__name__}, not bytes")
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError("malformed", f"payload of {len(payload)} bytes (max {MAX_PAYLOAD})")
    try:
        msg = _DECODER.decode(payload)
    except msgspec.ValidationError as err:
        raise _refusal(payload, str(err), expected) from None
    except Exception as err:    # msgspec.DecodeError, RecursionError, MemoryError, ...
        raise DecodeError("malformed", f"not one msgpack map ({type(err).__name__}: "
                          f"{str(err)[:120]})") from None
    check = _CHECKS.get(type(msg))
    if check is not None:
        check(msg)
    return msg


_AT = re.compile(r" - at `([^`]*)`$")
_WRONG_TYPE = re.compile(r"^Expected `[^`]+`, got `[^`]+`")
_STEP = re.compile(r"\.([A-Za-z_]\w*)|\[(\d+)\]")


def _refusal(payload: Any, text: str, expected: type | None) -> DecodeError:
    """The DecodeError for a payload msgspec refused with ``text`` (the failure path)."""
    try:
        raw = _RAW.decode(payload)
    except Exception:               # e.g. nested deeper than the interpreter allows
        raw = None
    if not isinstance(raw, dict):
        return DecodeError("malformed", f"not a map ({text[:160]})")
    header = _header(raw, expected)
    if header is not None:
        return header
    at = _AT.search(text)
    path = at.group(1) if at else None
    field = path[2:] if path is not None and path.startswith("$.") else None
    detail = text[:200]
    if (path == "key" or _WRONG_TYPE.match(text) or "missing required field" in text
            or "unknown field" in text or "matching regex" in text):
        return DecodeError("field", detail, field)
    value = _at_path(raw, path)
    if _has_nonfinite(value):
        return DecodeError("nonfinite", detail, field)
    return DecodeError("absurd", detail, field)


def _header(raw: dict, expected: type | None) -> DecodeError | None:
    """A type or version refusal from the wire tag (also for another build's
    ``{"T": type, "v": version}`` envelope), else None."""
    tag = raw.get("T")
    if not isinstance(tag, str):
        return DecodeError("type", f"no message type tag (T = {tag!r:.80})")
    name, sep, version = tag.partition("/")
    cls = _TYPES.get(name)
    if cls is None:
        return DecodeError("type", f"unknown message type {name!r:.80}")
    if expected is not None and cls is not expected:
        return DecodeError("type", f"expected {expected.TYPE}, got {cls.TYPE}")  # type: ignore[attr-defined]
    got: Any = version if sep else raw.get("v")
    if str(got) != str(cls.VERSION) or isinstance(got, bool):
        return DecodeError("version", f"{cls.TYPE} schema version {got!r:.40} (this build "
                           f"speaks {cls.VERSION})")
    return None


def _at_path(raw: Any, path: str | None) -> Any:
    """The value at a msgspec error path such as ``$.positions[3][1]`` (None if absent)."""
    if path is None or not path.startswith("$"):
        return None
    value = raw
    for name, index in _STEP.findall(path[1:]):
        try:
            value = value[name] if name else value[int(index)]
        except (KeyError, IndexError, TypeError, ValueError):
            return None
    return value


def _has_nonfinite(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` is, or holds (a few levels down), a NaN or an infinity."""
    if isinstance(value, float):
        return not math.isfinite(value)
    if depth >= 4:
        return False
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, list | tuple):
        return any(_has_nonfinite(v, depth + 1) for v in value[:64])
    return False


# -------------------------------------------------------------------- encoding


def encode(msg: m.Message) -> bytes:
    """Validate and pack one message (EncodeError if a value would be rejected)."""
    cls = type(msg)
    if _TYPES.get(getattr(cls, "TYPE", None)) is not cls:  # type: ignore[arg-type]
        raise EncodeError(f"not a message type: {cls.__name__}")
    try:
        payload = _ENCODER.encode(msg)
    except Exception as err:    # a value msgpack cannot carry (an int ≥ 2**64, an object)
        raise EncodeError(f"{cls.TYPE}: {type(err).__name__}: {err}") from None
    try:
        decode(payload, cls)
    except DecodeError as err:
        raise EncodeError(f"{cls.TYPE}: {err}") from None
    return payload
