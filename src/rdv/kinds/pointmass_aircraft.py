"""The point-mass aircraft of eq. 58 and its gradient law (eqs. 61-64), M = 3 only.

* State row [x, y, z, v, γ, ψ]: the position X, then λ = (v, γ, ψ) (m/s, rad, rad).
* Command U = (F_T N, F_N N, η rad). The controller's state is U itself, integrated by
  U(t) = U(t_prev) + (t − t_prev)·U̇ (eq. 62) from the wings-level trim. λ comes from
  the odometry's aux when the body sends it, else from inverting Ẋ = F(λ). Control
  table ``mass_kg``, ``v_min_mps``, ``v_max_mps``, ``bank_max_rad``, ``climb_max_rad``,
  ``K_u`` and ``K_lambda`` (one value or three).
* Body parameters (``[world.bodies.pointmass_aircraft]``): ``mass_kg``, ``g_mps2``,
  ``initial_airspeed_mps``. Odometry: position, velocity F(λ), heading ψ, aux λ.
  Failsafe: wings-level trim (F_T = m g sin γ, F_N = m g cos γ, η = 0), i.e. hold the
  present flight path. The world's speed bound caps the thrust at what reaches v_max in
  one step, F_T ≤ m·((v_max − v)/dt + g sin γ) (γ moves within the RK4 step, so v can
  pass v_max by about g·dt).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.kinds.base import (
    Body,
    InitialPose,
    Kind,
    Layout,
    OdomRows,
    checked,
    gains3,
    number,
    table,
)
from rdv.math.control import AircraftGains, aircraft_control_step, aircraft_trim
from rdv.math.dynamics import (
    AC_GAMMA,
    AC_LAMBDA,
    AC_POS,
    AC_PSI,
    AC_V,
    U_FN,
    U_FT,
    PointMassAircraftParams,
    flight_velocity,
    pointmass_aircraft_step,
)

__all__ = ["KIND", "AircraftBody", "AircraftControl", "aircraft_lambda"]

_STATE = Layout.of(("position", ("x_m", "y_m", "z_m")),
                   ("lambda", ("v_mps", "gamma_rad", "psi_rad")))
_COMMAND = Layout.of(("thrust", ("F_T_N",)), ("normal", ("F_N_N",)), ("bank", ("bank_rad",)))


@dataclass(frozen=True)
class AircraftBody:
    model: PointMassAircraftParams
    initial_airspeed_mps: float = 20.0


@dataclass(frozen=True)
class AircraftControl:
    gains: AircraftGains
    model: PointMassAircraftParams


def _check_dim(m: int) -> None:
    if m != 3:
        raise ConfigError("dim", f"aircraft fly in 3-D: the world needs M = 3, got {m}")


def state_layout(m: int) -> Layout:
    _check_dim(m)
    return _STATE


def command_layout(m: int) -> Layout:
    return _COMMAND


def body_params(mapping: Mapping[str, Any]) -> AircraftBody:
    d = PointMassAircraftParams()
    p = table(mapping, {"mass_kg": d.mass_kg, "g_mps2": d.g_mps2, "initial_airspeed_mps": 20.0})
    vals = {k: number(v, k) for k, v in p.items()}
    return checked(lambda: AircraftBody(
        PointMassAircraftParams(mass_kg=vals["mass_kg"], g_mps2=vals["g_mps2"]),
        number(vals["initial_airspeed_mps"], "initial_airspeed_mps", min_value=0.0,
               min_exclusive=True)), "params")


def init(pose: InitialPose, m: int, params: AircraftBody) -> np.ndarray:
    _check_dim(m)
    s = np.zeros(_STATE.size)
    s[AC_POS] = np.asarray(pose.position, dtype=np.float64)
    if pose.velocity is not None and np.linalg.norm(pose.velocity) > 0.0:
        vel = np.asarray(pose.velocity, dtype=np.float64)
        v = float(np.linalg.norm(vel))
        s[AC_V], s[AC_GAMMA], s[AC_PSI] = v, math.asin(vel[2] / v), math.atan2(vel[1], vel[0])
    else:
        s[AC_V] = params.initial_airspeed_mps
        s[AC_PSI] = 0.0 if pose.heading is None else float(pose.heading)
    return s


def step(states: np.ndarray, commands: np.ndarray, dt_s: float, params: AircraftBody
         ) -> np.ndarray:
    return pointmass_aircraft_step(states, commands, dt_s, params.model)


def odometry(states: np.ndarray, params: AircraftBody) -> OdomRows:
    lam = states[:, AC_LAMBDA]
    return OdomRows(positions=states[:, AC_POS].copy(), velocities=flight_velocity(lam),
                    headings=states[:, AC_PSI].copy(), aux=lam.copy())


def failsafe(states: np.ndarray, params: AircraftBody) -> np.ndarray:
    mg = params.model.mass_kg * params.model.g_mps2
    u = np.zeros((states.shape[0], 3))
    u[:, U_FT] = mg * np.sin(states[:, AC_GAMMA])
    u[:, U_FN] = mg * np.cos(states[:, AC_GAMMA])
    return u


def govern(states: np.ndarray, commands: np.ndarray, dt_s: float, params: AircraftBody,
           max_speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """U with F_T ≤ m·((v_max − v)/dt + g sin γ): no faster than v_max after the step."""
    model = params.model
    ft_max = model.mass_kg * ((max_speed_mps - states[:, AC_V]) / dt_s
                              + model.g_mps2 * np.sin(states[:, AC_GAMMA]))
    over = commands[:, U_FT] > ft_max
    if not over.any():
        return commands, over
    out = commands.copy()
    out[over, U_FT] = ft_max[over]
    return out, over


def start(positions: np.ndarray, rest: np.ndarray | None, heading_rad: float,
          params: AircraftBody) -> np.ndarray:
    """[X, λ]: ``rest`` is λ = (v, γ, ψ) (N, 3) (None: level at the initial airspeed,
    heading ``heading_rad``)."""
    n, m = positions.shape
    _check_dim(m)
    if rest is None:
        rest = np.column_stack([np.full(n, params.initial_airspeed_mps), np.zeros(n),
                                np.full(n, heading_rad)])
    s = np.empty((n, _STATE.size))
    s[:, AC_POS] = positions
    s[:, AC_V], s[:, AC_GAMMA], s[:, AC_PSI] = rest[:, 0], rest[:, 1], rest[:, 2]
    return s


def control_params(mapping: Mapping[str, Any]) -> AircraftControl:
    g, m = AircraftGains(), PointMassAircraftParams()
    w = "control."
    p = table(mapping, {"mass_kg": m.mass_kg, "v_min_mps": g.v_min_mps,
                        "v_max_mps": g.v_max_mps, "bank_max_rad": g.bank_max_rad,
                        "climb_max_rad": g.climb_max_rad, "K_u": g.K_u,
                        "K_lambda": g.K_lambda}, w)
    k_u, k_l = gains3(p["K_u"], "K_u", w), gains3(p["K_lambda"], "K_lambda", w)
    vals = {k: number(p[k], k, w) for k in ("mass_kg", "v_min_mps", "v_max_mps",
                                            "bank_max_rad", "climb_max_rad")}
    return checked(lambda: AircraftControl(
        AircraftGains(K_u=k_u, K_lambda=k_l, v_min_mps=vals["v_min_mps"],
                      v_max_mps=vals["v_max_mps"], bank_max_rad=vals["bank_max_rad"],
                      climb_max_rad=vals["climb_max_rad"]),
        PointMassAircraftParams(mass_kg=vals["mass_kg"])), "control")


def aircraft_lambda(odom: OdomRows) -> np.ndarray:
    """λ = (v, γ, ψ) (n, 3): from the odometry's aux when the body sends it, else by
    inverting Ẋ = F(λ): v = |Ẋ|, γ = asin(ż / v), ψ = atan2(ẏ, ẋ)."""
    if odom.aux.shape[1] >= 3:
        return np.asarray(odom.aux[:, :3], dtype=np.float64)
    out = np.empty((odom.velocities.shape[0], 3))
    for i, vel in enumerate(np.asarray(odom.velocities, dtype=np.float64)):
        v = float(np.linalg.norm(vel))
        if v <= 0.0:
            heading = 0.0 if odom.headings is None else float(odom.headings[i])
            out[i] = (0.0, 0.0, heading)
        else:
            out[i] = (v, math.asin(max(-1.0, min(1.0, vel[2] / v))),
                      math.atan2(vel[1], vel[0]))
    return out


def control(uc: np.ndarray, odom: OdomRows, params: AircraftControl,
            state: np.ndarray | None, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """U(t) = clamp(U(t − dt) + dt·U̇) (eqs. 61-64), U starting at trim; the state is U."""
    lam = aircraft_lambda(odom)
    U = aircraft_trim(lam, params.model) if state is None else state
    U = aircraft_control_step(lam, U, uc, dt_s, params.gains, params.model)
    return U, U


def sim_params(config: Any) -> tuple[AircraftBody, AircraftControl]:
    return (AircraftBody(config.aircraft, config.airspeed_mps),
            AircraftControl(config.aircraft_gains, config.aircraft))


KIND = Kind(
    name="pointmass_aircraft",
    doc="eq. 58; command U = (F_T N, F_N N, η rad), the integrated gradient law "
        "(eqs. 61-64); state [x, y, z, v, γ, ψ]; failsafe trim",
    control_params=control_params, control=control, command_layout=command_layout,
    body=Body(params=body_params, state_layout=state_layout, init=init, step=step,
              odometry=odometry, failsafe=failsafe, start=start, govern=govern),
    dims=(3,), sim_params=sim_params, sim_knobs=("aircraft", "aircraft_gains", "airspeed_mps"))
