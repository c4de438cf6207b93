"""Body-registry entries for the dynamical kinds (issue 4), for the world process.

One :class:`rdv.world.bodies.BodySpec` per kind around the pure step functions of
:mod:`rdv.math.dynamics` (the same ones the whole-swarm simulator uses). Rows are bodies of
one kind; state and command layouts (named slices, never bare numbers, in the code):

* ``double_integrator`` (eq. 33): state [X (M) m, Ẋ (M) m/s]; command U (M,) m/s².
  Params ``saturation_mps2`` (per-component |U_k| limit, none by default),
  ``drift_mps2`` (a force per unit mass on every body of the kind, (M,)),
  ``failsafe_damping_per_s`` (a silent agent's body brakes with U = −k·Ẋ; default 1).
  Odometry: position, velocity; no heading.
* ``car`` (eqs. 47-48, kinematic bicycle): state [x, y, θ, v] (+ [z] when M = 3: a car
  on the plane z = const, so cars can share a 3-D world with aircraft); command
  (ω_h rad/s, φ rad). Params ``wheel_radius_m``, ``wheelbase_m``, ``max_steer_rad``,
  ``max_wheel_speed_radps``. Odometry: position, velocity v·(cos θ, sin θ[, 0]), heading
  θ. Failsafe: stop (ω_h = 0, φ = 0).
* ``pointmass_aircraft`` (eq. 58), M = 3 only: state [x, y, z, v, γ, ψ]; command
  (F_T N, F_N N, η rad). Params ``mass_kg``, ``g_mps2``, ``initial_airspeed_mps``.
  Odometry: position, velocity F(λ), heading ψ, aux λ = (v, γ, ψ). Failsafe: wings-level
  trim (F_T = m g sin γ, F_N = m g cos γ, η = 0), i.e. hold the present flight path.

:func:`body_specs` returns the entries; the registry merges them at the end of
``rdv/world/bodies.py``::

    from rdv.world.body_kinds import body_specs  # noqa: E402
    BODIES.update(body_specs())

This module does not import ``rdv.world.bodies`` at import time (only inside functions), so
either module may be imported first without a cycle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rdv.comms.config import ConfigError, field_float
from rdv.math.dynamics import (
    AC_GAMMA,
    AC_LAMBDA,
    AC_POS,
    AC_PSI,
    AC_V,
    POSE_THETA,
    POSE_X,
    POSE_Y,
    U_FN,
    U_FT,
    CarParams,
    PointMassAircraftParams,
    car_rates,
    car_step,
    double_integrator_step,
    flight_velocity,
    pointmass_aircraft_step,
)

if TYPE_CHECKING:
    from rdv.world.bodies import BodySpec, InitialPose, OdomRows

__all__ = ["AircraftBody", "DoubleIntegratorBody", "body_specs"]

# Car state row: the pose (x, y, θ) at POSE_*, then the speed v, then z when M = 3.
CAR_V = 3
CAR_Z = 4
AC_STATE_SIZE = 6


def _params(mapping: Mapping[str, Any], allowed: dict[str, Any]) -> dict[str, Any]:
    out = dict(allowed)
    for key, value in mapping.items():
        if key not in allowed:
            raise ConfigError(key, f"unknown key; this body kind takes "
                              f"{', '.join(sorted(allowed))}")
        out[key] = value
    return out


def _odom_rows(**kw: np.ndarray | None) -> OdomRows:
    from rdv.world.bodies import OdomRows

    return OdomRows(**kw)


def _valid(fn):
    try:
        return fn()
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError("params", str(err)) from None


# --------------------------------------------------------------------------- double integrator


@dataclass(frozen=True)
class DoubleIntegratorBody:
    saturation_mps2: float | None = None
    drift_mps2: tuple[float, ...] | None = None
    failsafe_damping_per_s: float = 1.0


def _di_params(mapping: Mapping[str, Any]) -> DoubleIntegratorBody:
    p = _params(mapping, {"saturation_mps2": None, "drift_mps2": None,
                          "failsafe_damping_per_s": 1.0})
    sat = p["saturation_mps2"]
    if sat is not None:
        sat = field_float(sat, "saturation_mps2", min_value=0.0, min_exclusive=True)
    drift = p["drift_mps2"]
    if drift is not None:
        if not isinstance(drift, list | tuple) or not drift:
            raise ConfigError("drift_mps2", f"must be a list of M numbers, got {drift!r}")
        drift = tuple(field_float(x, "drift_mps2") for x in drift)
    k = field_float(p["failsafe_damping_per_s"], "failsafe_damping_per_s", min_value=0.0)
    return DoubleIntegratorBody(sat, drift, k)


def _di_init(pose: InitialPose, m: int, params: DoubleIntegratorBody) -> np.ndarray:
    x = np.asarray(pose.position, dtype=np.float64)
    v = np.zeros(m) if pose.velocity is None else np.asarray(pose.velocity, dtype=np.float64)
    return np.concatenate([x, v])


def _di_step(states: np.ndarray, commands: np.ndarray, dt_s: float,
             params: DoubleIntegratorBody) -> np.ndarray:
    m = commands.shape[1]
    drift = None
    if params.drift_mps2 is not None:
        if len(params.drift_mps2) != m:
            raise ValueError(f"drift_mps2 has {len(params.drift_mps2)} values, world M = {m}")
        drift = np.asarray(params.drift_mps2)
    x, v = double_integrator_step(states[:, :m], states[:, m:], commands, dt_s,
                                  saturation=params.saturation_mps2, drift=drift)
    return np.concatenate([x, v], axis=1)


def _di_odometry(states: np.ndarray, params: DoubleIntegratorBody) -> OdomRows:
    m = states.shape[1] // 2
    return _odom_rows(positions=states[:, :m], velocities=states[:, m:], headings=None,
                    aux=np.zeros((states.shape[0], 0)))


def _di_failsafe(states: np.ndarray, params: DoubleIntegratorBody) -> np.ndarray:
    m = states.shape[1] // 2
    return -params.failsafe_damping_per_s * states[:, m:]


# --------------------------------------------------------------------------- car


def _car_params(mapping: Mapping[str, Any]) -> CarParams:
    d = CarParams()
    p = _params(mapping, {"wheel_radius_m": d.wheel_radius_m, "wheelbase_m": d.wheelbase_m,
                          "max_steer_rad": d.max_steer_rad, "max_wheel_speed_radps": None})
    vals = {k: (None if v is None else field_float(v, k)) for k, v in p.items()}
    return _valid(lambda: CarParams(**vals))


def _car_check_dim(m: int) -> None:
    if m not in (2, 3):
        raise ConfigError("dim", f"cars drive in the plane: the world needs M = 2 or 3, "
                          f"got {m}")


def _car_init(pose: InitialPose, m: int, params: CarParams) -> np.ndarray:
    _car_check_dim(m)
    p = np.asarray(pose.position, dtype=np.float64)
    row = [p[0], p[1], 0.0 if pose.heading is None else float(pose.heading), 0.0]
    if m == 3:
        row.append(p[2])
    return np.asarray(row)


def _car_step(states: np.ndarray, commands: np.ndarray, dt_s: float, params: CarParams
              ) -> np.ndarray:
    out = states.copy()
    out[:, :POSE_THETA + 1] = car_step(states[:, :POSE_THETA + 1], commands[:, 0],
                                       commands[:, 1], dt_s, params)
    out[:, CAR_V] = car_rates(commands[:, 0], commands[:, 1], params)[0]
    return out


def _car_odometry(states: np.ndarray, params: CarParams) -> OdomRows:
    three = states.shape[1] > CAR_Z
    theta, v = states[:, POSE_THETA], states[:, CAR_V]
    cols = [states[:, POSE_X], states[:, POSE_Y]] + ([states[:, CAR_Z]] if three else [])
    vel = [v * np.cos(theta), v * np.sin(theta)] + ([np.zeros_like(v)] if three else [])
    return _odom_rows(positions=np.stack(cols, axis=1), velocities=np.stack(vel, axis=1),
                    headings=theta.copy(), aux=np.zeros((states.shape[0], 0)))


def _car_failsafe(states: np.ndarray, params: CarParams) -> np.ndarray:
    return np.zeros((states.shape[0], 2))


# --------------------------------------------------------------------------- aircraft


@dataclass(frozen=True)
class AircraftBody:
    model: PointMassAircraftParams
    initial_airspeed_mps: float = 20.0


def _ac_params(mapping: Mapping[str, Any]) -> AircraftBody:
    d = PointMassAircraftParams()
    p = _params(mapping, {"mass_kg": d.mass_kg, "g_mps2": d.g_mps2,
                          "initial_airspeed_mps": 20.0})
    vals = {k: field_float(v, k) for k, v in p.items()}
    return _valid(lambda: AircraftBody(
        PointMassAircraftParams(mass_kg=vals["mass_kg"], g_mps2=vals["g_mps2"]),
        field_float(vals["initial_airspeed_mps"], "initial_airspeed_mps", min_value=0.0,
                    min_exclusive=True)))


def _ac_init(pose: InitialPose, m: int, params: AircraftBody) -> np.ndarray:
    if m != 3:
        raise ConfigError("dim", f"aircraft fly in 3-D: the world needs M = 3, got {m}")
    s = np.zeros(AC_STATE_SIZE)
    s[AC_POS] = np.asarray(pose.position, dtype=np.float64)
    if pose.velocity is not None and np.linalg.norm(pose.velocity) > 0.0:
        vel = np.asarray(pose.velocity, dtype=np.float64)
        v = float(np.linalg.norm(vel))
        s[AC_V], s[AC_GAMMA], s[AC_PSI] = v, math.asin(vel[2] / v), math.atan2(vel[1], vel[0])
    else:
        s[AC_V] = params.initial_airspeed_mps
        s[AC_PSI] = 0.0 if pose.heading is None else float(pose.heading)
    return s


def _ac_step(states: np.ndarray, commands: np.ndarray, dt_s: float, params: AircraftBody
             ) -> np.ndarray:
    return pointmass_aircraft_step(states, commands, dt_s, params.model)


def _ac_odometry(states: np.ndarray, params: AircraftBody) -> OdomRows:
    lam = states[:, AC_LAMBDA]
    return _odom_rows(positions=states[:, AC_POS].copy(), velocities=flight_velocity(lam),
                    headings=states[:, AC_PSI].copy(), aux=lam.copy())


def _ac_failsafe(states: np.ndarray, params: AircraftBody) -> np.ndarray:
    mg = params.model.mass_kg * params.model.g_mps2
    u = np.zeros((states.shape[0], 3))
    u[:, U_FT] = mg * np.sin(states[:, AC_GAMMA])
    u[:, U_FN] = mg * np.cos(states[:, AC_GAMMA])
    return u


def body_specs() -> dict[str, BodySpec]:
    """The BodySpec of each dynamical kind, keyed by kind."""
    from rdv.world.bodies import BodySpec

    return {
        "double_integrator": BodySpec(
            kind="double_integrator", make_params=_di_params, state_size=lambda m: 2 * m,
            command_size=lambda m: m, init=_di_init, step=_di_step, odometry=_di_odometry,
            failsafe=_di_failsafe,
            doc="Ẍ = sat(U) + drift; command U (M,) m/s²; state [X, Ẋ]; failsafe U = −k·Ẋ"),
        "car": BodySpec(
            kind="car", make_params=_car_params, state_size=lambda m: 4 if m == 2 else 5,
            command_size=lambda m: 2, init=_car_init, step=_car_step,
            odometry=_car_odometry, failsafe=_car_failsafe,
            doc="kinematic bicycle; command (ω_h, φ); state [x, y, θ, v(, z)]; failsafe stop"),
        "pointmass_aircraft": BodySpec(
            kind="pointmass_aircraft", make_params=_ac_params, state_size=lambda m: 6,
            command_size=lambda m: 3, init=_ac_init, step=_ac_step, odometry=_ac_odometry,
            failsafe=_ac_failsafe,
            doc="eq. 58; command (F_T, F_N, η); state [x, y, z, v, γ, ψ]; failsafe trim"),
    }
