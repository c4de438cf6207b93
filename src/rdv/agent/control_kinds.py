"""Controller-registry entries for the dynamical kinds (issue 4), for the agent process.

One :class:`rdv.agent.controllers.ControllerSpec` per kind, each a thin adapter from the
agent's own odometry (:class:`rdv.agent.controllers.OdomView`) and its guidance Uc to the pure
controllers of :mod:`rdv.math.control`. Only the agent's own state is used; a neighbour's
velocity never is. Command layouts match the world's bodies (:mod:`rdv.world.body_kinds`):

* ``double_integrator``: u = U (M,) m/s² (eq. 36; eq. 34 when Kd = 0). Control table
  keys ``b`` (1/s, default 2) and ``Kd`` (1/s, default 0). Choose them with the control
  period T: the sampled damping over-corrects unless T·(b + Kd) < 1 (diverges at ≥ 2).
* ``car``: u = (ω_h rad/s, φ rad) (eqs. 49-50). Keys ``K1``, ``K2`` and the agent's model
  of its car: ``wheel_radius_m``, ``wheelbase_m``, ``max_steer_rad``.
* ``pointmass_aircraft``: u = (F_T N, F_N N, η rad) (eqs. 61-64). The controller's state
  is U itself and the sim time of its last update; U starts at wings-level trim. Keys
  ``mass_kg``, ``v_min_mps``, ``v_max_mps``, ``bank_max_rad``, ``climb_max_rad``,
  ``K_u`` and ``K_lambda`` (one value or three).
* ``fixed_wing``: a MAVLink vehicle flown by ``rdv agent --kind fixed_wing`` (no world
  body). u = (v_cmd m/s, γ_cmd rad, ψ̇_cmd rad/s, η rad, ψ rad), ENU: the speed,
  flight-path and turn setpoints of the gradient law (eqs. 61-64) and the heading they
  refer to. The guidance runs on orbit centres (:func:`rdv.math.control.orbit_centres`).
  Keys (:class:`FixedWingControl`): ``cruise_mps``, ``v_min_mps``, ``v_max_mps``,
  ``loiter_bank_rad``, ``loiter_radius_m``, ``bank_max_rad``, ``heading_gain``,
  ``altitude_m``, ``altitude_gain``, ``climb_max_mps``, ``mass_kg``, ``gradient_time_s``,
  ``horizon_s``.

:func:`controller_specs` returns the entries; the registry merges them at the end of
``rdv/agent/controllers.py``::

    from rdv.agent.control_kinds import controller_specs  # noqa: E402
    CONTROLLERS.update(controller_specs())

This module does not import ``rdv.agent.controllers`` at import time (only inside
:func:`controller_specs`), so either module may be imported first without a cycle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rdv.comms.config import ConfigError, field_float
from rdv.math.control import (
    AircraftGains,
    CarGains,
    DoubleIntegratorGains,
    aircraft_aim_velocity,
    aircraft_control_step,
    aircraft_setpoints,
    aircraft_trim,
    car_control,
    double_integrator_control,
    loiter_radius_m,
    orbit_centres,
    orbit_turn_rate,
)
from rdv.math.dynamics import CarParams, PointMassAircraftParams

if TYPE_CHECKING:
    from rdv.agent.controllers import ControllerSpec, OdomView

__all__ = ["AircraftControl", "CarControl", "FixedWingControl", "controller_specs",
           "fixed_wing_command", "lambda_from_odometry"]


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


# --------------------------------------------------------------------------- fixed wing


@dataclass(frozen=True)
class FixedWingControl:
    """A fixed-wing agent's control parameters (defaults: a C172 at 50 m/s TAS).

    cruise_mps        true airspeed flown throughout (transit and loiter).
    loiter_radius_m   orbit radius R: v²/(g tan loiter_bank) unless set larger; every
                      aircraft of a swarm must use the same R (its neighbours' orbit
                      centres are computed with it).
    bank_max_rad      turn-rate limit g·tan(bank_max)/cruise of the ψ̇ demand.
    heading_gain      k_ψ of :func:`rdv.math.control.orbit_turn_rate`, 1/s.
    altitude_m        altitude to hold, m above the swarm origin; None: the altitude at
                      the first telemetry (the scenario's start altitude).
    altitude_gain, climb_max_mps   ḣ = clip(k_h·Δh, ±climb_max).
    gradient_time_s   time constant of the gradient law: K_u = (m², (m v)², (v/g)²)/τ.
    horizon_s         look-ahead T of :func:`rdv.math.control.aircraft_setpoints`.
    """

    gains: AircraftGains
    model: PointMassAircraftParams
    cruise_mps: float
    loiter_radius_m: float
    turn_rate_max_rps: float
    heading_gain: float
    altitude_m: float | None
    altitude_gain: float
    climb_max_mps: float
    horizon_s: float


_FW_DEFAULTS: dict[str, Any] = {
    "cruise_mps": 50.0, "v_min_mps": 38.0, "v_max_mps": 60.0,
    "loiter_bank_rad": math.radians(30.0), "loiter_radius_m": 0.0,
    "bank_max_rad": math.radians(40.0), "heading_gain": 0.3, "altitude_m": None,
    "altitude_gain": 0.1, "climb_max_mps": 3.0, "mass_kg": 1100.0,
    "gradient_time_s": 0.5, "horizon_s": 2.0}


def _fw_params(mapping: Mapping[str, Any]) -> FixedWingControl:
    p = _params(mapping, _FW_DEFAULTS)
    vals = {k: _num(p[k], k, min_value=0.0, min_exclusive=True)
            for k in _FW_DEFAULTS if k not in ("altitude_m", "loiter_radius_m")}
    r_set = _num(p["loiter_radius_m"], "loiter_radius_m", min_value=0.0)
    alt = None if p["altitude_m"] is None else _num(p["altitude_m"], "altitude_m")
    v, m, g = vals["cruise_mps"], vals["mass_kg"], 9.81
    if not vals["v_min_mps"] <= v <= vals["v_max_mps"]:
        raise ConfigError("control.cruise_mps", f"must lie in [v_min_mps, v_max_mps] = "
                          f"[{vals['v_min_mps']:g}, {vals['v_max_mps']:g}], got {v:g}")
    for key in ("loiter_bank_rad", "bank_max_rad"):
        if not vals[key] < math.pi / 2:
            raise ConfigError(f"control.{key}", f"must be < π/2, got {vals[key]}")
    if not vals["loiter_bank_rad"] <= vals["bank_max_rad"]:
        raise ConfigError("control.loiter_bank_rad", "must not exceed bank_max_rad")
    r_min = loiter_radius_m(v, vals["loiter_bank_rad"], g)
    if r_set and r_set < r_min:
        raise ConfigError("control.loiter_radius_m", f"{r_set:g} m is tighter than the turn "
                          f"limit allows at {v:g} m/s: R ≥ v²/(g tan φ) = {r_min:.0f} m")
    tau = vals["gradient_time_s"]
    k_u = (m * m / tau, (m * v) ** 2 / tau, (v / g) ** 2 / tau)
    k_l = (1.0 / vals["horizon_s"], 1.0 / (vals["horizon_s"] * v * v), 1.0 / (v * v))
    return _wrap(lambda: FixedWingControl(
        gains=AircraftGains(K_u=k_u, K_lambda=k_l, v_min_mps=vals["v_min_mps"],
                            v_max_mps=vals["v_max_mps"], bank_max_rad=vals["bank_max_rad"],
                            climb_max_rad=math.radians(10.0), thrust_min_N=-0.3 * m * g,
                            thrust_max_N=0.3 * m * g, normal_max_N=2.0 * m * g),
        model=PointMassAircraftParams(mass_kg=m, g_mps2=g),
        cruise_mps=v, loiter_radius_m=max(r_set, r_min),
        turn_rate_max_rps=g * math.tan(vals["bank_max_rad"]) / v,
        heading_gain=vals["heading_gain"], altitude_m=alt,
        altitude_gain=vals["altitude_gain"], climb_max_mps=vals["climb_max_mps"],
        horizon_s=vals["horizon_s"]))


def _fw_points(positions: np.ndarray, velocities: np.ndarray, params: FixedWingControl
               ) -> np.ndarray:
    return orbit_centres(positions, velocities, params.loiter_radius_m)


def fixed_wing_command(uc: np.ndarray, odom: OdomView, params: FixedWingControl,
                       state: tuple[float, np.ndarray, float] | None
                       ) -> tuple[np.ndarray, Any]:
    """Uc of the orbit centre → ψ̇ demand → aim velocity → U (eqs. 61-64) → setpoints.

    odom: position (3,) ENU m, velocity (3,) ENU m/s (from the vehicle's telemetry).
    State: (t of the last update, U (1, 3), altitude to hold). Returns u = (v_cmd, γ_cmd,
    ψ̇_cmd, η, ψ) (see the module docstring).
    """
    lam = lambda_from_odometry(odom)[None, :]
    if state is None:
        alt = params.altitude_m if params.altitude_m is not None else float(odom.position[2])
        t_prev, U = odom.t, aircraft_trim(lam, params.model)
    else:
        t_prev, U, alt = state
    uc_xy = np.asarray(uc, dtype=np.float64)[None, :2]
    rate = orbit_turn_rate(lam, uc_xy, params.loiter_radius_m, params.heading_gain,
                           params.turn_rate_max_rps)
    climb = np.clip(params.altitude_gain * (alt - float(odom.position[2])),
                    -params.climb_max_mps, params.climb_max_mps)
    gamma = math.asin(max(-1.0, min(1.0, float(climb) / params.cruise_mps)))
    aim = aircraft_aim_velocity(lam, rate, params.cruise_mps, gamma, params.gains)
    dt = min(max(0.0, odom.t - t_prev), 0.25)     # a long gap is not integrated whole
    U_new = aircraft_control_step(lam, U, aim, dt, params.gains, params.model)
    if not np.isfinite(U_new).all():               # never let a NaN into the integrator
        raise ValueError(f"non-finite control from λ={lam[0].tolist()}, Uc={uc!r}")
    U = U_new
    sp = aircraft_setpoints(lam, U, params.model, params.horizon_s)[0]
    u = np.array([sp[0], sp[1], sp[2], sp[3], lam[0, 2]])
    return u, (odom.t, U, alt)


def controller_specs() -> dict[str, ControllerSpec]:
    """The ControllerSpec of each dynamical kind, keyed by kind."""
    from rdv.agent.controllers import ControllerSpec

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
        "fixed_wing": ControllerSpec(
            kind="fixed_wing", command=fixed_wing_command, make_params=_fw_params,
            command_size=lambda m: 5, guidance_point=_fw_points,
            doc="u = (v_cmd m/s, γ_cmd rad, ψ̇_cmd rad/s, η rad, ψ rad) for a MAVLink "
                "vehicle; guidance on orbit centres"),
    }
