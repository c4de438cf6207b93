"""Typed-config helpers shared by every process: one error type, field checks whose
messages name the file (when there is one) and the field, and the swarm's geodetic
origin as a scenario or the command line gives it."""

from __future__ import annotations

import math
from typing import Any

from rdv.math.geodesy import GeodeticPoint

__all__ = ["ConfigError", "SettingsWarning", "field_float", "field_int", "geodetic_origin",
           "parse_origin"]


class ConfigError(ValueError):
    """A bad configuration value. ``str(err)`` is one line naming the source and field."""

    def __init__(self, field: str, message: str, source: str | None = None) -> None:
        self.field = field
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")


class SettingsWarning(UserWarning):
    """Settings that are accepted but make a run meaningless (L ≥ N, an unstable step), a
    run that diverged, or what a tool leaves out of a scenario: one sentence each. ``rdv``
    prints each as one line, ``rdv <command>: warning: <message>``."""


def field_float(value: Any, field: str, *, source: str | None = None,
                min_value: float | None = None,
                min_exclusive: bool = False, max_value: float | None = None) -> float:
    """``value`` as a finite float within the given bounds, or ConfigError."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(field, f"must be a number, got {value!r}", source)
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(field, f"must be finite, got {value!r}", source)
    if min_value is not None and (v < min_value or (min_exclusive and v == min_value)):
        op = ">" if min_exclusive else "≥"
        raise ConfigError(field, f"must be {op} {min_value:g}, got {value!r}", source)
    if max_value is not None and v > max_value:
        raise ConfigError(field, f"must be ≤ {max_value:g}, got {value!r}", source)
    return v


def field_int(value: Any, field: str, *, source: str | None = None, min_value: int | None = None,
              max_value: int | None = None) -> int:
    """``value`` as an int within the given bounds, or ConfigError."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(field, f"must be an integer, got {value!r}", source)
    if min_value is not None and value < min_value:
        raise ConfigError(field, f"must be ≥ {min_value}, got {value!r}", source)
    if max_value is not None and value > max_value:
        raise ConfigError(field, f"must be ≤ {max_value}, got {value!r}", source)
    return int(value)


def geodetic_origin(value: Any, field: str, *, source: str | None = None) -> GeodeticPoint:
    """The swarm's geodetic origin from [lat_deg, lon_deg(, alt_m)] (alt 0 when absent)."""
    if not isinstance(value, list | tuple) or len(value) not in (2, 3):
        raise ConfigError(field, "must be [lat_deg, lon_deg] or [lat_deg, lon_deg, alt_m], "
                          f"got {value!r}", source)
    lat = field_float(value[0], field, source=source, min_value=-89.0, max_value=89.0)
    lon = field_float(value[1], field, source=source, min_value=-180.0, max_value=180.0)
    alt = (field_float(value[2], field, source=source, min_value=-500.0, max_value=9000.0)
           if len(value) == 3 else 0.0)
    return GeodeticPoint.from_degrees(lat, lon, alt)


def parse_origin(text: str, flag: str = "--origin") -> GeodeticPoint:
    """:func:`geodetic_origin` from the command-line form ``LAT,LON[,ALT_M]``."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(flag, f"expected LAT,LON[,ALT_M] in degrees, got {text!r}") from None
    return geodetic_origin(values, flag)
