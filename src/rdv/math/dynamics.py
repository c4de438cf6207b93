"""Body dynamics, as pure step functions over explicit numpy state (no I/O).

Every step function maps (state, input, dt) to the next state and never mutates its
arguments. The whole-swarm simulator (``rdv.sim.core``) and the world process integrate
bodies with these same functions, and the controllers in ``rdv.math.control`` use the same
model functions (:func:`car_rates`, :func:`flight_velocity`, :func:`flight_rates`) as
their model of the body, so there is one copy of each equation.

Bodies (paper section IV), N agents at once:

* **Single integrator** Ẋ = U (eq. 4 read as a velocity command): positions X (N, M) m,
  U (N, M) m/s.
* **Double integrator** Ẍ = U (eq. 33), unit mass: X (N, M) m, Ẋ (N, M) m/s, U (N, M)
  m/s² (a force per unit mass; "force" and "acceleration" are the same number here).
* **Car-like UGV** (eqs. 47-48, with erratum 3 of the README's "Errata in the
  equations"): pose P = (x, y, θ) (N, 3) in m, m, rad; inputs the rear-wheel angular
  speed ω_h (N,) rad/s and the front-wheel steering angle φ (N,) rad. Kinematic bicycle:
  v = r·ω_h, ω = θ̇ = v·tan φ / Ln.
* **Point-mass aircraft** (eq. 58): state (x, y, z, v, γ, ψ) (N, 6) in m, m, m, m/s,
  rad, rad; input U = (F_T, F_N, η) (N, 3) in N, N, rad.

Both actuated inputs (U of the integrators) may be saturated per component,
|U_k| ≤ U_max, and the integrators accept an external drift term added *after* the
actuator (it does not pass through the saturation): a velocity for the single
integrator, a force per unit mass for the double integrator.

Inputs are held constant over a step (zero-order hold, as a sampled controller holds
its command). The integrators and the car are integrated exactly under that hold; the
aircraft, which has no closed form, with one classical RK4 step.

State layouts are named, never magic numbers: ``POSE_X, POSE_Y, POSE_THETA`` for the
car; ``AC_X .. AC_PSI`` (and the slices ``AC_POS``, ``AC_LAMBDA``) for the aircraft;
``U_FT, U_FN, U_ETA`` for the aircraft input.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "AC_GAMMA",
    "AC_LAMBDA",
    "AC_POS",
    "AC_PSI",
    "AC_V",
    "AC_X",
    "AC_Y",
    "AC_Z",
    "INTEGRATORS",
    "LAM_GAMMA",
    "LAM_PSI",
    "LAM_V",
    "POSE_THETA",
    "POSE_X",
    "POSE_XY",
    "POSE_Y",
    "U_ETA",
    "U_FN",
    "U_FT",
    "CarParams",
    "PointMassAircraftParams",
    "car_rates",
    "car_step",
    "double_integrator_step",
    "euler_step",
    "flight_rates",
    "flight_velocity",
    "limit_speed",
    "pointmass_aircraft_step",
    "rk4_step",
    "saturate",
    "single_integrator_step",
    "wrap_angle_rad",
]

VectorField = Callable[[np.ndarray], np.ndarray]

# Car pose P = (x, y, θ).
POSE_X, POSE_Y, POSE_THETA = 0, 1, 2
POSE_XY = slice(POSE_X, POSE_Y + 1)

# Point-mass aircraft state (x, y, z, v, γ, ψ): position X, then λ = (v, γ, ψ).
AC_X, AC_Y, AC_Z, AC_V, AC_GAMMA, AC_PSI = 0, 1, 2, 3, 4, 5
AC_POS = slice(AC_X, AC_Z + 1)
AC_LAMBDA = slice(AC_V, AC_PSI + 1)
# Indices into λ = (v, γ, ψ) alone.
LAM_V, LAM_GAMMA, LAM_PSI = 0, 1, 2
# Aircraft input U = (F_T, F_N, η).
U_FT, U_FN, U_ETA = 0, 1, 2


# --------------------------------------------------------------------------- helpers


def wrap_angle_rad(angle_rad: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (−π, π] (elementwise). π maps to π, −π maps to π."""
    a = np.asarray(angle_rad, dtype=np.float64)
    w = np.mod(a + math.pi, 2.0 * math.pi) - math.pi      # [−π, π)
    return np.where(w <= -math.pi, w + 2.0 * math.pi, w)


def saturate(u: np.ndarray, limit: float | np.ndarray | None) -> np.ndarray:
    """Per-component actuator saturation: clip every component to [−limit, limit].

    ``limit`` is a scalar, or broadcastable to ``u`` (one limit per component or agent);
    None means no saturation (``u`` is returned as is). Limits must be ≥ 0.
    """
    if limit is None:
        return u
    lim = np.asarray(limit, dtype=np.float64)
    if (lim < 0.0).any():
        raise ValueError(f"saturation limits must be ≥ 0; got {lim}")
    return np.clip(u, -lim, lim)


def limit_speed(velocity_mps: np.ndarray, limit_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows (N, M) of velocities scaled down, direction kept, to |v| ≤ ``limit_mps``; and
    the (N,) bool mask of the rows that were. Rows within the limit are returned bit for
    bit (the same array when none is over)."""
    v = np.asarray(velocity_mps, dtype=np.float64)
    if v.size and np.abs(v).max() * math.sqrt(v.shape[1]) <= limit_mps:  # none can be over
        return v, np.zeros(v.shape[0], dtype=bool)
    speed = np.sqrt((v * v).sum(axis=1))
    over = speed > limit_mps
    if not over.any():
        return v, over
    out = v.copy()
    out[over] *= (limit_mps / speed[over])[:, None]
    return out, over


def _with_drift(u: np.ndarray, drift: np.ndarray | None) -> np.ndarray:
    return u if drift is None else u + np.asarray(drift, dtype=np.float64)


# --------------------------------------------------------------------------- integrators


def single_integrator_step(positions_m: np.ndarray, velocity_mps: np.ndarray, dt_s: float,
                           *, saturation: float | np.ndarray | None = None,
                           drift: np.ndarray | None = None) -> np.ndarray:
    """X(t + dt) = X + dt·(sat(U) + drift) for Ẋ = U held over the step.

    positions_m (N, M) m; velocity_mps (N, M) m/s; ``saturation`` the per-component
    limit U_max in m/s; ``drift`` a velocity (N, M) or (M,) m/s added after the actuator.
    """
    return positions_m + dt_s * _with_drift(saturate(velocity_mps, saturation), drift)


def double_integrator_step(pos_m: np.ndarray, vel_mps: np.ndarray, accel_cmd: np.ndarray,
                           dt_s: float, *, saturation: float | np.ndarray | None = None,
                           drift: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One step of Ẍ = sat(U) + drift (eq. 33 with actuator limits and a drift force).

    pos_m (N, M) m, vel_mps (N, M) m/s, accel_cmd U (N, M) m/s² (unit mass: the force),
    ``saturation`` the per-component limit |U_k| ≤ U_max, ``drift`` an external force per
    unit mass (N, M) or (M,) m/s² that bypasses the actuator. The acceleration is held
    over the step, and the step is exact for that hold:
    X' = X + dt·Ẋ + ½dt²·a,  Ẋ' = Ẋ + dt·a.  Returns (X', Ẋ').
    """
    a = _with_drift(saturate(accel_cmd, saturation), drift)
    return pos_m + dt_s * vel_mps + (0.5 * dt_s * dt_s) * a, vel_mps + dt_s * a


def euler_step(f: VectorField, x: np.ndarray, dt_s: float, fx: np.ndarray | None = None
               ) -> np.ndarray:
    """One explicit Euler step of ẋ = f(x). ``fx`` is f(x) when the caller already has it."""
    return x + dt_s * (f(x) if fx is None else fx)


def rk4_step(f: VectorField, x: np.ndarray, dt_s: float, fx: np.ndarray | None = None
             ) -> np.ndarray:
    """One classical Runge-Kutta (RK4) step of ẋ = f(x); ``fx`` as for euler_step."""
    k1 = f(x) if fx is None else fx
    k2 = f(x + 0.5 * dt_s * k1)
    k3 = f(x + 0.5 * dt_s * k2)
    k4 = f(x + dt_s * k3)
    return x + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


INTEGRATORS: dict[str, Callable[..., np.ndarray]] = {
    "euler": euler_step,
    "rk4": rk4_step,
}


# --------------------------------------------------------------------------- car-like UGV


@dataclass(frozen=True)
class CarParams:
    """Geometry and limits of a front-wheel-steered, rear-wheel-driven car (Fig. 7).

    wheel_radius_m        r, radius of the rear (driven) wheels.
    wheelbase_m           Ln, distance from the front axle to the rear axle line.
    max_steer_rad         |φ| ≤ φ_max < π/2, the mechanical steering stop.
    max_wheel_speed_radps |ω_h| ≤ this (None: unlimited).
    """

    wheel_radius_m: float = 0.05
    wheelbase_m: float = 0.25
    max_steer_rad: float = math.radians(35.0)
    max_wheel_speed_radps: float | None = None

    def __post_init__(self) -> None:
        if not (self.wheel_radius_m > 0.0 and math.isfinite(self.wheel_radius_m)):
            raise ValueError(f"wheel_radius_m must be > 0; got {self.wheel_radius_m}")
        if not (self.wheelbase_m > 0.0 and math.isfinite(self.wheelbase_m)):
            raise ValueError(f"wheelbase_m must be > 0; got {self.wheelbase_m}")
        if not 0.0 < self.max_steer_rad < math.pi / 2:
            raise ValueError(f"max_steer_rad must be in (0, π/2); got {self.max_steer_rad}")
        if self.max_wheel_speed_radps is not None and not self.max_wheel_speed_radps > 0.0:
            raise ValueError("max_wheel_speed_radps must be > 0 or None; "
                             f"got {self.max_wheel_speed_radps}")


def car_rates(wheel_speed_radps: np.ndarray, steer_rad: np.ndarray, params: CarParams
              ) -> tuple[np.ndarray, np.ndarray]:
    """λ = Q(U) for the car (eq. 48, erratum 3): v = r·ω_h, ω = v·tan φ / Ln.

    The printed second row, ω = r·Ln·ω_h·tan φ, has units of m·rad/s, not rad/s: the
    bicycle's rear axle turns about the instantaneous centre at distance Ln / tan φ, so
    ω = v / (Ln / tan φ). The inputs are first limited to the car's stops (|φ| ≤ φ_max,
    |ω_h| ≤ ω_h,max). Inputs (N,) rad/s and rad; returns v (N,) m/s and ω (N,) rad/s.
    """
    wh = np.asarray(wheel_speed_radps, dtype=np.float64)
    if params.max_wheel_speed_radps is not None:
        wh = saturate(wh, params.max_wheel_speed_radps)
    phi = saturate(np.asarray(steer_rad, dtype=np.float64), params.max_steer_rad)
    v = params.wheel_radius_m * wh
    return v, v * np.tan(phi) / params.wheelbase_m


def car_step(pose: np.ndarray, wheel_speed_radps: np.ndarray, steer_rad: np.ndarray,
             dt_s: float, params: CarParams) -> np.ndarray:
    """Advance car poses (N, 3) = (x, y, θ) [m, m, rad] by dt_s under held (ω_h, φ).

    Ṗ = F(P)·λ with F = [[cos θ, 0], [sin θ, 0], [0, 1]] and λ = (v, ω) = car_rates(...)
    (eqs. 47-48). With v and ω constant over the step the path is a circular arc, which is
    integrated exactly: the chord has length v·dt·sinc(ω·dt/2) along θ + ω·dt/2 (this form
    has no division by ω, so straight driving is exact too). θ is wrapped to (−π, π].
    """
    P = np.asarray(pose, dtype=np.float64)
    v, w = car_rates(wheel_speed_radps, steer_rad, params)
    half = 0.5 * w * dt_s
    chord = v * dt_s * np.sinc(half / math.pi)          # np.sinc(x) = sin(πx)/(πx)
    mid = P[:, POSE_THETA] + half
    out = np.empty_like(P)
    out[:, POSE_X] = P[:, POSE_X] + chord * np.cos(mid)
    out[:, POSE_Y] = P[:, POSE_Y] + chord * np.sin(mid)
    out[:, POSE_THETA] = wrap_angle_rad(P[:, POSE_THETA] + w * dt_s)
    return out


# --------------------------------------------------------------------------- point-mass aircraft


@dataclass(frozen=True)
class PointMassAircraftParams:
    """Point-mass aircraft of eq. 58.

    mass_kg          m, the point mass.
    g_mps2           g, gravity.
    v_floor_mps      the body never flies slower than this (a numerical guard of the model,
                     whose γ̇ and ψ̇ divide by v; it is not a stall model). Airspeed
                     limits proper belong to the controller.
    gamma_limit_rad  |γ| is kept ≤ this < π/2 (ψ̇ divides by cos γ; again a guard).
    """

    mass_kg: float = 10.0
    g_mps2: float = 9.81
    v_floor_mps: float = 1.0
    gamma_limit_rad: float = math.radians(80.0)

    def __post_init__(self) -> None:
        if not self.mass_kg > 0.0:
            raise ValueError(f"mass_kg must be > 0; got {self.mass_kg}")
        if not self.g_mps2 >= 0.0:
            raise ValueError(f"g_mps2 must be ≥ 0; got {self.g_mps2}")
        if not self.v_floor_mps > 0.0:
            raise ValueError(f"v_floor_mps must be > 0; got {self.v_floor_mps}")
        if not 0.0 < self.gamma_limit_rad < math.pi / 2:
            raise ValueError(f"gamma_limit_rad must be in (0, π/2); got {self.gamma_limit_rad}")


def flight_velocity(lam: np.ndarray) -> np.ndarray:
    """Ẋ = F(λ) (eq. 57-58): the ground velocity (N, 3) m/s of λ = (v, γ, ψ) (N, 3).

    F(λ) = v·(cos γ cos ψ, cos γ sin ψ, sin γ).
    """
    v, gam, psi = lam[:, LAM_V], lam[:, LAM_GAMMA], lam[:, LAM_PSI]
    cg = np.cos(gam)
    return np.stack([v * cg * np.cos(psi), v * cg * np.sin(psi), v * np.sin(gam)], axis=1)


def flight_rates(lam: np.ndarray, U: np.ndarray, params: PointMassAircraftParams
                 ) -> np.ndarray:
    """λ̇ = Q(λ, U) (eq. 58) for λ = (v, γ, ψ) (N, 3) and U = (F_T, F_N, η) (N, 3).

    v̇ = F_T/m − g sin γ;  γ̇ = F_N cos η /(m v) − g cos γ / v;
    ψ̇ = F_N sin η /(m v cos γ).  Returns (N, 3) in m/s², rad/s, rad/s.
    """
    m, g = params.mass_kg, params.g_mps2
    v, gam = lam[:, LAM_V], lam[:, LAM_GAMMA]
    ft, fn, eta = U[:, U_FT], U[:, U_FN], U[:, U_ETA]
    cg = np.cos(gam)
    return np.stack([ft / m - g * np.sin(gam),
                     fn * np.cos(eta) / (m * v) - g * cg / v,
                     fn * np.sin(eta) / (m * v * cg)], axis=1)


def _aircraft_derivative(state: np.ndarray, U: np.ndarray, params: PointMassAircraftParams
                         ) -> np.ndarray:
    lam = state[:, AC_LAMBDA]
    out = np.empty_like(state)
    out[:, AC_POS] = flight_velocity(lam)
    out[:, AC_LAMBDA] = flight_rates(lam, U, params)
    return out


def _aircraft_guard(state: np.ndarray, params: PointMassAircraftParams) -> np.ndarray:
    state[:, AC_V] = np.maximum(state[:, AC_V], params.v_floor_mps)
    state[:, AC_GAMMA] = np.clip(state[:, AC_GAMMA], -params.gamma_limit_rad,
                                 params.gamma_limit_rad)
    return state


def pointmass_aircraft_step(state: np.ndarray, U: np.ndarray, dt_s: float,
                            params: PointMassAircraftParams) -> np.ndarray:
    """Advance point-mass aircraft states (N, 6) = (x, y, z, v, γ, ψ) by dt_s (eq. 58).

    U (N, 3) = (F_T [N], F_N [N], η [rad]) is held over the step; one RK4 step. The model
    guards of :class:`PointMassAircraftParams` (v ≥ v_floor, |γ| ≤ γ_limit) are applied
    to the intermediate and final states, and ψ is wrapped to (−π, π].
    """
    s = np.asarray(state, dtype=np.float64)
    u = np.asarray(U, dtype=np.float64)

    def f(x: np.ndarray) -> np.ndarray:
        return _aircraft_derivative(_aircraft_guard(x.copy(), params), u, params)

    out = _aircraft_guard(rk4_step(f, s, dt_s), params)
    out[:, AC_PSI] = wrap_angle_rad(out[:, AC_PSI])
    return out
