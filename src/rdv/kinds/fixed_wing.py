"""The fixed-wing aircraft flown over MAVLink (``rdv agent --kind fixed_wing``), M = 3.

Its body is a MAVLink vehicle (``rdv uav-bridge``, or a real autopilot), not the
world's: the kind has a controller and no :class:`rdv.kinds.base.Body`.

* Guidance on orbit centres (:func:`rdv.math.control.orbit_centres`): an aircraft cannot
  stop at the rendezvous point, so eq. 4 runs on the centres of the circles of radius R
  the aircraft would fly turning left now.
* The command depends on the control key ``interface``, the autopilot interface the
  agent flies it through (both are what ArduPlane honours in GUIDED):

  - ``"reposition"`` (the default): u = (c_x m, c_y m, h m, R m, 0), ENU: the orbit centre
    to loiter about, c = o + clip(Uc·τ, ≤ D) (:func:`reposition_centre`: o the aircraft's
    own orbit centre, τ ``reposition_lead_s``, D ``reposition_max_lead_m``), the altitude
    h above the swarm origin and the radius R, sent as MAV_CMD_DO_REPOSITION. State: the
    altitude it holds.
  - ``"attitude"``: u = (v_cmd m/s, γ_cmd rad, ψ̇_cmd rad/s, η rad, ψ rad), ENU: the
    speed, flight-path and turn setpoints of the gradient law (eqs. 61-64) and the
    heading they refer to; η is flown as SET_ATTITUDE_TARGET roll. State: U = (F_T, F_N,
    η) and the altitude it holds.

  The command layout names the attitude interface's columns; with ``reposition`` the
  same five columns carry (c_x, c_y, h, R, 0).
* Control table (:class:`FixedWingControl`): ``interface``, ``cruise_mps``,
  ``v_min_mps``, ``v_max_mps``, ``loiter_bank_rad``, ``loiter_radius_m``,
  ``bank_max_rad``, ``heading_gain``, ``altitude_m``, ``altitude_gain``,
  ``climb_max_mps``, ``mass_kg``, ``gradient_time_s``, ``horizon_s``,
  ``reposition_lead_s``, ``reposition_max_lead_m``, ``reposition_rate_hz``, ``launch``,
  ``launch_alt_m``.
* The simulated vehicle a scenario may ask ``rdv up`` to start for it
  (:class:`VehicleSpec`): ``backend`` (:data:`VEHICLE_BACKENDS`), ``aircraft``
  (:data:`SIMULATED_AIRCRAFT`), ``airspeed`` (start TAS).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.kinds.base import Kind, Layout, OdomRows, checked, number, table
from rdv.kinds.pointmass_aircraft import aircraft_lambda
from rdv.math.control import (
    AircraftGains,
    aircraft_aim_velocity,
    aircraft_control_step,
    aircraft_setpoints,
    aircraft_trim,
    loiter_radius_m,
    orbit_centres,
    orbit_turn_rate,
)
from rdv.math.dynamics import PointMassAircraftParams

__all__ = ["INTERFACES", "KIND", "SIMULATED_AIRCRAFT", "VEHICLE_BACKENDS", "FixedWingControl",
           "VehicleSpec", "reposition_centre"]

INTERFACES = ("reposition", "attitude")

# What `rdv uav-bridge` flies (its backends, and the airframes whose inner loops were
# tuned: the bridge's own tables, checked equal to these by a unit test).
VEHICLE_BACKENDS = ("jsbsim", "pointmass")
SIMULATED_AIRCRAFT = ("J3Cub", "c172p", "c172x")

_COMMAND = Layout.of(("speed", ("v_cmd_mps",)), ("flight_path", ("gamma_cmd_rad",)),
                     ("turn_rate", ("turn_rate_cmd_rps",)), ("bank", ("bank_rad",)),
                     ("heading", ("psi_rad",)))
_MAX_STEP_S = 0.25     # a longer gap between two fixes is not integrated whole


@dataclass(frozen=True)
class VehicleSpec:
    """The simulated vehicle of a fixed-wing agent (what `rdv up` starts a bridge with)."""

    aircraft: str = "c172x"
    airspeed_mps: float = 50.0
    backend: str = "jsbsim"

    def __post_init__(self) -> None:
        if self.backend not in VEHICLE_BACKENDS:
            raise ConfigError("backend", f"must be one of {', '.join(VEHICLE_BACKENDS)}, "
                              f"got {self.backend!r}")
        if self.aircraft not in SIMULATED_AIRCRAFT:
            raise ConfigError("aircraft", f"no tuned bridge for {self.aircraft!r}; supported: "
                              f"{', '.join(SIMULATED_AIRCRAFT)}")


@dataclass(frozen=True)
class FixedWingControl:
    """A fixed-wing agent's control parameters (defaults: a C172 at 50 m/s TAS).

    interface         "reposition" (guided loiter about a moving orbit centre) or
                      "attitude" (eqs. 61-64 flown as a bank angle); see the module
                      docstring.
    cruise_mps        true airspeed flown throughout (transit and loiter).
    loiter_radius_m   orbit radius R: v²/(g tan loiter_bank) unless set larger; every
                      aircraft of a swarm must use the same R (its neighbours' orbit
                      centres are computed with it).
    turn_rate_max_rps turn-rate limit g·tan(bank_max)/cruise of the ψ̇ demand.
    heading_gain      k_ψ of :func:`rdv.math.control.orbit_turn_rate`, 1/s.
    altitude_m        altitude to hold, m above the swarm origin; None: the altitude at
                      the first command (the agent's take-over of its vehicle; with
                      ``rdv up``'s emulated vehicles, the scenario's start altitude).
    altitude_gain, climb_max_mps   ḣ = clip(k_h·Δh, ±climb_max).
    horizon_s         look-ahead T of :func:`rdv.math.control.aircraft_setpoints`.
    gains             of the gradient law: K_u = (m², (m v)², (v/g)²)/τ (τ the table's
                      ``gradient_time_s``).
    reposition_lead_s τ: the commanded orbit centre leads the aircraft's own by Uc·τ.
    reposition_max_lead_m  D: ... by at most this far.
    reposition_rate_hz     how often the agent re-sends it (sim time).
    launch            whether the agent takes its vehicle off (mode TAKEOFF, arm; see
                      :mod:`rdv.mavlink.launch`): false by default, when it only takes
                      over a vehicle already armed and airborne; ``rdv agent --launch``
                      sets it too.
    launch_alt_m      the take-off altitude (TKOFF_ALT), m above home.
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
    interface: str = "reposition"
    reposition_lead_s: float = 6.0
    reposition_max_lead_m: float = 3000.0
    reposition_rate_hz: float = 1.0
    launch: bool = False
    launch_alt_m: float = 50.0


_DEFAULTS: dict[str, Any] = {
    "interface": "reposition", "reposition_lead_s": 6.0, "reposition_max_lead_m": 3000.0,
    "reposition_rate_hz": 1.0, "cruise_mps": 50.0, "v_min_mps": 38.0, "v_max_mps": 60.0,
    "loiter_bank_rad": math.radians(30.0), "loiter_radius_m": 0.0,
    "bank_max_rad": math.radians(40.0), "heading_gain": 0.3, "altitude_m": None,
    "altitude_gain": 0.1, "climb_max_mps": 3.0, "mass_kg": 1100.0,
    "gradient_time_s": 0.5, "horizon_s": 2.0, "launch": False, "launch_alt_m": 50.0}


def command_layout(m: int) -> Layout:
    return _COMMAND


def control_params(mapping: Mapping[str, Any]) -> FixedWingControl:
    w = "control."
    p = table(mapping, _DEFAULTS, w)
    vals = {k: number(p[k], k, w, min_value=0.0, min_exclusive=True)
            for k in _DEFAULTS
            if k not in ("altitude_m", "loiter_radius_m", "interface", "launch")}
    if not isinstance(p["launch"], bool):
        raise ConfigError("control.launch", f"must be true or false, got {p['launch']!r}")
    if not 5.0 <= vals["launch_alt_m"] <= 1000.0:
        raise ConfigError("control.launch_alt_m", f"must be in [5, 1000] m above home, got "
                          f"{vals['launch_alt_m']:g}")
    if p["interface"] not in INTERFACES:
        raise ConfigError("control.interface", f"must be one of {', '.join(INTERFACES)}, "
                          f"got {p['interface']!r}")
    r_set = number(p["loiter_radius_m"], "loiter_radius_m", w, min_value=0.0)
    alt = None if p["altitude_m"] is None else number(p["altitude_m"], "altitude_m", w)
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
    return checked(lambda: FixedWingControl(
        gains=AircraftGains(K_u=k_u, K_lambda=k_l, v_min_mps=vals["v_min_mps"],
                            v_max_mps=vals["v_max_mps"], bank_max_rad=vals["bank_max_rad"],
                            climb_max_rad=math.radians(10.0), thrust_min_N=-0.3 * m * g,
                            thrust_max_N=0.3 * m * g, normal_max_N=2.0 * m * g),
        model=PointMassAircraftParams(mass_kg=m, g_mps2=g),
        cruise_mps=v, loiter_radius_m=max(r_set, r_min),
        turn_rate_max_rps=g * math.tan(vals["bank_max_rad"]) / v,
        heading_gain=vals["heading_gain"], altitude_m=alt,
        altitude_gain=vals["altitude_gain"], climb_max_mps=vals["climb_max_mps"],
        horizon_s=vals["horizon_s"], interface=p["interface"],
        reposition_lead_s=vals["reposition_lead_s"],
        reposition_max_lead_m=vals["reposition_max_lead_m"],
        reposition_rate_hz=vals["reposition_rate_hz"], launch=p["launch"],
        launch_alt_m=vals["launch_alt_m"]), "control")


def guidance_point(positions: np.ndarray, velocities: np.ndarray, params: FixedWingControl
                   ) -> np.ndarray:
    return orbit_centres(positions, velocities, params.loiter_radius_m)


def reposition_centre(uc: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                      params: FixedWingControl) -> np.ndarray:
    """The orbit centres to loiter about, (n, 2) m ENU: c = o + clip(Uc·τ, ≤ D), with o
    each aircraft's own orbit centre (counter-clockwise, radius R) and Uc (n, ≥ 2) its
    guidance."""
    o = orbit_centres(positions, velocities, params.loiter_radius_m)[:, :2]
    lead = np.asarray(uc, dtype=np.float64)[:, :2] * params.reposition_lead_s
    n = np.hypot(lead[:, 0], lead[:, 1])
    scale = np.where(n > params.reposition_max_lead_m,
                     params.reposition_max_lead_m / np.maximum(n, 1e-300), 1.0)
    return o + lead * scale[:, None]


def control(uc: np.ndarray, odom: OdomRows, params: FixedWingControl,
            state: tuple[np.ndarray, np.ndarray] | None, dt_s: float
            ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The command rows of ``params.interface`` (see the module docstring).

    odom: positions (n, 3) ENU m, velocities (n, 3) ENU m/s (the vehicle's telemetry).
    reposition: (c_x, c_y, h, R, 0) rows (:func:`reposition_centre`). attitude: Uc of the
    orbit centre → ψ̇ demand → aim velocity → U (eqs. 61-64) → setpoints.
    State: (U (n, 3), altitudes to hold (n,)). Raises ValueError rather than let a NaN
    into the integrator (or out as an orbit centre).
    """
    z = odom.positions[:, 2]
    if state is None:
        alt = np.full(z.shape, params.altitude_m) if params.altitude_m is not None else z.copy()
        U = None
    else:
        U, alt = state
    if params.interface == "reposition":
        c = reposition_centre(uc, odom.positions, odom.velocities, params)
        if not np.isfinite(c).all():
            raise ValueError(f"non-finite orbit centre from Uc={uc.tolist()}")
        n = c.shape[0]
        return (np.column_stack([c, alt, np.full(n, params.loiter_radius_m), np.zeros(n)]),
                (np.zeros((n, 3)) if U is None else U, alt))
    lam = aircraft_lambda(odom)
    if U is None:
        U = aircraft_trim(lam, params.model)
    rate = orbit_turn_rate(lam, uc[:, :2], params.loiter_radius_m, params.heading_gain,
                           params.turn_rate_max_rps)
    climb = np.clip(params.altitude_gain * (alt - z), -params.climb_max_mps,
                    params.climb_max_mps)
    gamma = np.array([math.asin(max(-1.0, min(1.0, float(c) / params.cruise_mps)))
                      for c in climb])
    aim = aircraft_aim_velocity(lam, rate, params.cruise_mps, gamma, params.gains)
    U_new = aircraft_control_step(lam, U, aim, min(dt_s, _MAX_STEP_S), params.gains,
                                  params.model)
    if not np.isfinite(U_new).all():
        raise ValueError(f"non-finite control from λ={lam.tolist()}, Uc={uc.tolist()}")
    sp = aircraft_setpoints(lam, U_new, params.model, params.horizon_s)
    return np.column_stack([sp, lam[:, 2]]), (U_new, alt)


KIND = Kind(
    name="fixed_wing",
    doc="u = (c_x, c_y, h, R, 0) m (interface reposition) or (v_cmd m/s, γ_cmd rad, ψ̇_cmd "
        "rad/s, η rad, ψ rad) (attitude) for a MAVLink vehicle; guidance on orbit centres",
    control_params=control_params, control=control, command_layout=command_layout,
    guidance_point=guidance_point, dims=(3,))
