"""The double integrator Ẍ = U (eq. 33, unit mass) and its NADF controller (eqs. 34-36).

* State row [X (M) m, Ẋ (M) m/s].
* Command U (M,) m/s² (a force per unit mass): Ud = Uc − b·Ẋ − K_d·Un (eq. 36; eq. 34
  when K_d = 0), from the agent's own velocity only. Control table ``b`` (1/s, default
  2) and ``Kd`` (1/s, default 0). Choose them with the control period T: the sampled
  damping over-corrects unless T·(b + Kd) < 1, and diverges at T·(b + Kd) ≥ 2.
* Body parameters (``[world.bodies.double_integrator]``): ``saturation_mps2``
  (per-component |U_k| limit, none by default), ``drift_mps2`` (a force per unit mass
  added after the actuator: (M,) for every body of the kind; the simulator also takes
  one row per agent), ``failsafe_damping_per_s`` (a silent agent's body brakes with
  U = −k·Ẋ; default 1). Odometry: position, velocity; no heading. The world's speed
  bound limits the commanded acceleration so that |Ẋ + dt·U| ≤ v_max (the drift, an
  outside force, still adds to it).
* With a separation to keep, the body tracks the projected guidance with a lag, so its
  command also brakes, at rate b + Kd, any part of its own velocity that closes on a
  neighbour faster than the barrier allows (:func:`rdv.math.separation.brake`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.kinds import integrators
from rdv.kinds.base import Body, Kind, Layout, OdomRows, axes, checked, number, table
from rdv.kinds.integrators import Drift, drift_rows
from rdv.math.control import DoubleIntegratorGains, double_integrator_control
from rdv.math.dynamics import double_integrator_step, limit_speed, saturate
from rdv.math.separation import Clearance, brake

__all__ = ["KIND", "DoubleIntegratorBody"]


@dataclass(frozen=True)
class DoubleIntegratorBody:
    saturation_mps2: float | None = None
    drift_mps2: Drift | None = None
    failsafe_damping_per_s: float = 1.0


def command_layout(m: int) -> Layout:
    return Layout.of(("force", axes("u_mps2", m)))


def body_params(mapping: Mapping[str, Any]) -> DoubleIntegratorBody:
    sat, drift, p = integrators.table_with_limits(mapping, "mps2", failsafe_damping_per_s=1.0)
    k = number(p["failsafe_damping_per_s"], "failsafe_damping_per_s", min_value=0.0)
    return DoubleIntegratorBody(sat, drift, k)


def step(states: np.ndarray, commands: np.ndarray, dt_s: float,
         params: DoubleIntegratorBody) -> np.ndarray:
    m = commands.shape[1]
    x, v = double_integrator_step(states[:, :m], states[:, m:], commands, dt_s,
                                  saturation=params.saturation_mps2,
                                  drift=drift_rows(params.drift_mps2, states.shape[0], m))
    return np.concatenate([x, v], axis=1)


def failsafe(states: np.ndarray, params: DoubleIntegratorBody) -> np.ndarray:
    m = states.shape[1] // 2
    return -params.failsafe_damping_per_s * states[:, m:]


def start(positions: np.ndarray, rest: np.ndarray | None, heading_rad: float,
          params: DoubleIntegratorBody) -> np.ndarray:
    """[X, Ẋ]: ``rest`` is the start velocities (N, M) (None: at rest)."""
    vel = np.zeros_like(positions) if rest is None else rest
    return np.concatenate([positions, vel], axis=1)


def actuated(commands: np.ndarray, params: DoubleIntegratorBody) -> np.ndarray:
    return saturate(commands, params.saturation_mps2)


def govern(states: np.ndarray, commands: np.ndarray, dt_s: float,
           params: DoubleIntegratorBody, max_speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """sat(U), then, where Ẋ + dt·U would be faster than max_speed_mps, the acceleration
    to Ẋ + dt·U scaled down to that speed (saturated again)."""
    m = commands.shape[1]
    a = actuated(commands, params)
    v = states[:, m:]
    v_next, over = limit_speed(v + dt_s * a, max_speed_mps)
    if over.any():
        a = a.copy()
        a[over] = actuated((v_next[over] - v[over]) / dt_s, params)
    return a, over


def control_params(mapping: Mapping[str, Any]) -> DoubleIntegratorGains:
    p = table(mapping, {"b": 2.0, "Kd": 0.0}, "control.")
    b = number(p["b"], "b", "control.", min_value=0.0)
    kd = number(p["Kd"], "Kd", "control.", min_value=0.0)
    return checked(lambda: DoubleIntegratorGains(b=b, Kd=kd), "control")


def control(uc: np.ndarray, odom: OdomRows, params: DoubleIntegratorGains, state: None,
            dt_s: float) -> tuple[np.ndarray, None]:
    return double_integrator_control(odom.velocities, uc, params), None


def control_apart(uc: np.ndarray, odom: OdomRows, params: DoubleIntegratorGains, state: None,
                  dt_s: float, clearances: list[Clearance]) -> tuple[np.ndarray, None]:
    out = double_integrator_control(odom.velocities, uc, params)
    for i, c in enumerate(clearances):
        out[i] += brake(odom.velocities[i], c, params.b + params.Kd)
    return out, None


def check_period(params: DoubleIntegratorGains, period_s: float) -> None:
    if period_s * (params.b + params.Kd) >= 2.0:
        raise ConfigError("dt", f"dt·(b + Kd) = {period_s * (params.b + params.Kd):.3g} ≥ 2: "
                          "the sampled damping would diverge; use dt < "
                          f"{2.0 / (params.b + params.Kd):.3g} s")


def sim_params(config: Any) -> tuple[DoubleIntegratorBody, DoubleIntegratorGains]:
    return (DoubleIntegratorBody(config.saturation, config.drift),
            DoubleIntegratorGains(b=config.b, Kd=config.Kd))


KIND = Kind(
    name="double_integrator",
    doc="Ẍ = sat(U) + drift; command U = Uc − b·Ẋ − Kd·Un (eq. 36), (M,) m/s²; state "
        "[X, Ẋ]; failsafe U = −k·Ẋ",
    control_params=control_params, control=control, command_layout=command_layout,
    body=Body(params=body_params, state_layout=integrators.layout, init=integrators.init,
              step=step, odometry=integrators.odometry, failsafe=failsafe, start=start,
              actuated=actuated, lead=integrators.lead, govern=govern),
    sim_params=sim_params, sim_knobs=("b", "Kd", "saturation", "drift"),
    describe=lambda p: {"b": p.b, "Kd": p.Kd}, check_period=check_period,
    control_apart=control_apart)
