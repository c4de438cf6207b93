"""What the single and the double integrator share: their state row [X (M) m, Ẋ (M) m/s],
and their body's actuator limit and external drift (``saturation_<unit>``,
``drift_<unit>`` in their ``[world.bodies.<kind>]`` tables)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.kinds.base import InitialPose, Layout, OdomRows, axes, number, table

__all__ = ["Drift", "drift_rows", "init", "layout", "lead", "odometry", "table_with_limits"]

Drift = tuple[float, ...] | tuple[tuple[float, ...], ...]


def table_with_limits(mapping: Mapping[str, Any], unit: str, **extra: Any
                      ) -> tuple[float | None, Drift | None, dict[str, Any]]:
    """(saturation, drift, the rest of the table) from a body table whose keys are
    ``saturation_<unit>`` (a per-component |U_k| limit, none by default),
    ``drift_<unit>`` (added after the actuator: one M-vector for every body of the kind,
    or, in the simulator, one row per agent) and ``extra`` (with their defaults)."""
    sat_key, drift_key = f"saturation_{unit}", f"drift_{unit}"
    p = table(mapping, {sat_key: None, drift_key: None, **extra})
    sat = p.pop(sat_key)
    if sat is not None:
        sat = number(sat, sat_key, min_value=0.0, min_exclusive=True)
    return sat, _drift(p.pop(drift_key), drift_key), p


def _drift(value: Any, key: str) -> Drift | None:
    if value is None:
        return None
    if not isinstance(value, list | tuple) or not value:
        raise ConfigError(key, f"must be a list of M numbers, got {value!r}")
    if all(isinstance(row, list | tuple) for row in value):
        return tuple(tuple(number(x, key) for x in row) for row in value)
    return tuple(number(x, key) for x in value)


def drift_rows(drift: Drift | None, n: int, m: int) -> np.ndarray | None:
    """The drift as an array that broadcasts over n rows of M: (M,), (1, M) or (n, M)."""
    if drift is None:
        return None
    arr = np.asarray(drift, dtype=np.float64)
    if arr.shape[-1] != m or (arr.ndim == 2 and arr.shape[0] not in (1, n)):
        raise ValueError(f"the drift has shape {arr.shape}; the rows are ({n}, {m})")
    return arr


def layout(m: int) -> Layout:
    return Layout.of(("position", axes("pos_m", m)), ("velocity", axes("vel_mps", m)))


def init(pose: InitialPose, m: int, params: Any) -> np.ndarray:
    x = np.asarray(pose.position, dtype=np.float64)
    v = np.zeros(m) if pose.velocity is None else np.asarray(pose.velocity, dtype=np.float64)
    return np.concatenate([x, v])


def odometry(states: np.ndarray, params: Any) -> OdomRows:
    m = states.shape[1] // 2
    return OdomRows(positions=states[:, :m], velocities=states[:, m:], headings=None,
                    aux=np.zeros((states.shape[0], 0)))


def lead(row: np.ndarray, position: np.ndarray, velocity: np.ndarray, params: Any
         ) -> np.ndarray:
    return np.concatenate([position, velocity])
