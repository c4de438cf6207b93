"""The single integrator Ẋ = U (eq. 4 read as a velocity command).

* State row [X (M) m, U (M) m/s]: the position and the velocity applied over the last
  step, which is the body's velocity (what odometry reports).
* Command U (M,) m/s: the guidance itself, U = Uc. No control parameters.
* Body parameters (``[world.bodies.single_integrator]``): ``saturation_mps``, a
  per-component actuator limit |U_k| ≤ this (none by default), and ``drift_mps``, an
  external velocity added after the actuator ((M,) for every body of the kind; the
  simulator also takes one row per agent). Failsafe: U = 0. The world's speed bound
  scales U down to |U| ≤ v_max (its direction kept), after the saturation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.kinds import integrators
from rdv.kinds.base import Body, Kind, Layout, OdomRows, axes, table
from rdv.kinds.integrators import Drift, drift_rows
from rdv.math.dynamics import limit_speed, saturate, single_integrator_step

__all__ = ["KIND", "SingleIntegratorBody"]


@dataclass(frozen=True)
class SingleIntegratorBody:
    saturation_mps: float | None = None
    drift_mps: Drift | None = None


def command_layout(m: int) -> Layout:
    return Layout.of(("velocity", axes("u_mps", m)))


def body_params(mapping: Mapping[str, Any]) -> SingleIntegratorBody:
    sat, drift, _ = integrators.table_with_limits(mapping, "mps")
    return SingleIntegratorBody(sat, drift)


def step(states: np.ndarray, commands: np.ndarray, dt_s: float,
         params: SingleIntegratorBody) -> np.ndarray:
    m = commands.shape[1]
    drift = drift_rows(params.drift_mps, states.shape[0], m)
    x = single_integrator_step(states[:, :m], commands, dt_s, saturation=params.saturation_mps,
                               drift=drift)
    v = actuated(commands, params)
    return np.concatenate([x, v if drift is None else v + drift], axis=1)


def failsafe(states: np.ndarray, params: SingleIntegratorBody) -> np.ndarray:
    return np.zeros((states.shape[0], states.shape[1] // 2))


def start(positions: np.ndarray, rest: np.ndarray | None, heading_rad: float,
          params: SingleIntegratorBody) -> np.ndarray:
    """[X, U = 0] (a single integrator has no state beyond its position)."""
    return np.concatenate([positions, np.zeros_like(positions)], axis=1)


def actuated(commands: np.ndarray, params: SingleIntegratorBody) -> np.ndarray:
    return saturate(commands, params.saturation_mps)


def govern(states: np.ndarray, commands: np.ndarray, dt_s: float,
           params: SingleIntegratorBody, max_speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """sat(U), then scaled to |U| ≤ max_speed_mps."""
    return limit_speed(actuated(commands, params), max_speed_mps)


def control_params(mapping: Mapping[str, Any]) -> None:
    table(mapping, {}, "control.")
    return None


def control(uc: np.ndarray, odom: OdomRows, params: None, state: None, dt_s: float
            ) -> tuple[np.ndarray, None]:
    """U = Uc (M,) m/s."""
    return uc, None


def sim_params(config: Any) -> tuple[SingleIntegratorBody, None]:
    return SingleIntegratorBody(config.saturation, config.drift), None


KIND = Kind(
    name="single_integrator", doc="Ẋ = U; command U = Uc (M,) m/s; state [X, U]; failsafe U = 0",
    control_params=control_params, control=control, command_layout=command_layout,
    body=Body(params=body_params, state_layout=integrators.layout, init=integrators.init,
              step=step, odometry=integrators.odometry, failsafe=failsafe, start=start,
              actuated=actuated, lead=integrators.lead, govern=govern),
    sim_params=sim_params, sim_knobs=("saturation", "drift"))
