"""Controller-registry entries for the dynamical kinds (issue 4), for the agent process.

One :class:`agent.controllers.ControllerSpec` per kind, each a thin adapter from the
agent's own odometry (:class:`agent.controllers.OdomView`) and its guidance Uc to the pure
controllers of :mod:`agent.control`. Only the agent's own state is used; a neighbour's
velocity never is. Command layouts match the world's bodies (:mod:`world.body_kinds`):

* ``double_integrator``: u = U (M,) m/s² (eq. 36; eq. 34 when Kd = 0). Control table
  keys ``b`` (1/s, default 2) and ``Kd`` (1/s, default 0). Choose them with the control
  period T: the sampled damping over-corrects unless T·(b + Kd) < 1 (diverges at ≥ 2).
* ``car``: u = (ω_h rad/s, φ rad) (eqs. 49-50). Keys ``K1``, ``K2`` and the agent's model
  of its car: ``wheel_radius_m``, ``wheelbase_m``, ``max_steer_rad``.
* ``pointmass_aircraft``: u = (F_T N, F_N N, η rad) (eqs. 61-64). The controller's state
  is U itself and the sim time of its last update; U starts at wings-level trim. Keys
  ``mass_kg``, ``v_min_mps``, ``v_max_mps``, ``bank_max_rad``, ``climb_max_rad``,
  ``K_u`` and ``K_lambda`` (one value or three).

:func:`controller_specs` returns the entries; the registry merges them at the end of
``agent/controllers.py``::

    from agent.control_kinds import controller_specs  # noqa: E402
    CONTROLLERS.update(controller_specs())

This module does not import ``agent.controllers`` at import time (only inside
:func:`controller_specs`), so either module may be imported first without a cycle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from agent.control import (
    AircraftGains,
    CarGains,
    DoubleIntegratorGains,
    aircraft_control_step,
    aircraft_trim,
    car_control,
    double_integrator_control,
)
from comms.config import ConfigError, field_float
from world.dynamics import CarParams, PointMassAircraftParams

if TYPE_CHECKING:
    from agent.controllers import ControllerSpec, OdomView

__all__ = ["AircraftControl", "CarControl", "controller_specs", "lambda_from_odometry"]


def _params(mapping: Mapping[str, Any], allowed: dict[str, Any]) -> dict[str, Any]:
    """The control table with defaults filled in; ConfigError naming an unknown key."""
    out = dict(allowed)
    for key, value in mapping.items():
        if key not in allowed:
            raise ConfigError(f"control.{key}", f"unknown key; this kind takes "
                              f"{', '.join(sorted(allowed))}")
        out[key] = value
    return out


def _num(value: Any, key: str, **bounds: Any) -> float:
    return field_float(value, f"control.{key}", **bounds)


def _gain3(value: Any, key: str) -> float | tuple[float, float, float]:
    if isinstance(value, list | tuple):
        if len(value) != 3:
            raise ConfigError(f"control.{key}", f"must be one number or three, got {value!r}")
        return tuple(_num(v, key, min_value=0.0, min_exclusive=True) for v in value)
    return _num(value, key, min_value=0.0, min_exclusive=True)


def _wrap(fn):
    """Turn the dataclasses' ValueError into a ConfigError on the control table."""
    try:
        return fn()
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError("control", str(err)) from None


# --------------------------------------------------------------------------- double integrator


def _di_params(mapping: Mapping[str, Any]) -> DoubleIntegratorGains:
    p = _params(mapping, {"b": 2.0, "Kd": 0.0})
    b = _num(p["b"], "b", min_value=0.0)
    kd = _num(p["Kd"], "Kd", min_value=0.0)
    return _wrap(lambda: DoubleIntegratorGains(b=b, Kd=kd))


def _di_command(uc: np.ndarray, odom: OdomView, params: DoubleIntegratorGains, state: Any
                ) -> tuple[np.ndarray, Any]:
    return double_integrator_control(odom.velocity, uc, params), None


# --------------------------------------------------------------------------- car


@dataclass(frozen=True)
class CarControl:
    gains: CarGains
    model: CarParams


def _car_params(mapping: Mapping[str, Any]) -> CarControl:
    d = CarParams()
    p = _params(mapping, {"K1": 0.5, "K2": 4.0, "wheel_radius_m": d.wheel_radius_m,
                          "wheelbase_m": d.wheelbase_m, "max_steer_rad": d.max_steer_rad})
    vals = {k: _num(v, k) for k, v in p.items()}
    return _wrap(lambda: CarControl(
        CarGains(K1=vals["K1"], K2=vals["K2"]),
        CarParams(wheel_radius_m=vals["wheel_radius_m"], wheelbase_m=vals["wheelbase_m"],
                  max_steer_rad=vals["max_steer_rad"])))


def _car_command(uc: np.ndarray, odom: OdomView, params: CarControl, state: Any
                 ) -> tuple[np.ndarray, Any]:
    if odom.heading is None:
        raise ValueError("car odometry carries no heading")
    pose = np.array([[odom.position[0], odom.position[1], odom.heading]])
    wheel, steer = car_control(pose, np.asarray(uc, dtype=np.float64)[None, :2],
                               params.gains, params.model)
    return np.array([wheel[0], steer[0]]), None


# --------------------------------------------------------------------------- aircraft


@dataclass(frozen=True)
class AircraftControl:
    gains: AircraftGains
    model: PointMassAircraftParams


def _ac_params(mapping: Mapping[str, Any]) -> AircraftControl:
    g, m = AircraftGains(), PointMassAircraftParams()
    p = _params(mapping, {"mass_kg": m.mass_kg, "v_min_mps": g.v_min_mps,
                          "v_max_mps": g.v_max_mps, "bank_max_rad": g.bank_max_rad,
                          "climb_max_rad": g.climb_max_rad, "K_u": g.K_u,
                          "K_lambda": g.K_lambda})
    k_u, k_l = _gain3(p["K_u"], "K_u"), _gain3(p["K_lambda"], "K_lambda")
    vals = {k: _num(p[k], k) for k in ("mass_kg", "v_min_mps", "v_max_mps", "bank_max_rad",
                                      "climb_max_rad")}
    return _wrap(lambda: AircraftControl(
        AircraftGains(K_u=k_u, K_lambda=k_l, v_min_mps=vals["v_min_mps"],
                      v_max_mps=vals["v_max_mps"], bank_max_rad=vals["bank_max_rad"],
                      climb_max_rad=vals["climb_max_rad"]),
        PointMassAircraftParams(mass_kg=vals["mass_kg"])))


def lambda_from_odometry(odom: OdomView) -> np.ndarray:
    """λ = (v, γ, ψ) (3,): from the odometry's aux when the body sends it, else by
    inverting Ẋ = F(λ): v = |Ẋ|, γ = asin(ż / v), ψ = atan2(ẏ, ẋ)."""
    if odom.aux.size >= 3:
        return np.asarray(odom.aux[:3], dtype=np.float64)
    vel = np.asarray(odom.velocity, dtype=np.float64)
    v = float(np.linalg.norm(vel))
    if v <= 0.0:
        return np.array([0.0, 0.0, odom.heading or 0.0])
    return np.array([v, math.asin(max(-1.0, min(1.0, vel[2] / v))),
                     math.atan2(vel[1], vel[0])])


def _ac_command(uc: np.ndarray, odom: OdomView, params: AircraftControl,
                state: tuple[float, np.ndarray] | None) -> tuple[np.ndarray, Any]:
    """U(t) = U(t_prev) + (t − t_prev)·U̇ (eq. 62), U starting at trim."""
    lam = lambda_from_odometry(odom)[None, :]
    if state is None:
        return aircraft_trim(lam, params.model)[0], (odom.t, aircraft_trim(lam, params.model))
    t_prev, U = state
    U = aircraft_control_step(lam, U, np.asarray(uc, dtype=np.float64)[None, :],
                              max(0.0, odom.t - t_prev), params.gains, params.model)
    return U[0].copy(), (odom.t, U)


def controller_specs() -> dict[str, ControllerSpec]:
    """The ControllerSpec of each dynamical kind, keyed by kind."""
    from agent.controllers import ControllerSpec

    return {
        "double_integrator": ControllerSpec(
            kind="double_integrator", command=_di_command, make_params=_di_params,
            command_size=lambda m: m,
            doc="u = Uc − b·Ẋ − Kd·Un (eq. 36), (M,) m/s²; keys b, Kd"),
        "car": ControllerSpec(
            kind="car", command=_car_command, make_params=_car_params,
            command_size=lambda m: 2,
            doc="u = (ω_h rad/s, φ rad) = Q⁻¹(K1|Uc|, K2·wrap(arg Uc − θ)) (eqs. 49-50)"),
        "pointmass_aircraft": ControllerSpec(
            kind="pointmass_aircraft", command=_ac_command, make_params=_ac_params,
            command_size=lambda m: 3,
            doc="u = (F_T N, F_N N, η rad), integrated gradient law (eqs. 61-64)"),
    }
