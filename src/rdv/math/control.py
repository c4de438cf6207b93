"""Guidance-to-control conversion for dynamical agents (paper section IV), pure numpy.

Every controller here turns the agent's guidance velocity Uc_i (eq. 4, from
:mod:`rdv.math.guidance`) into the control signal of its own body, using **only its own
state** (its own velocity, pose or flight state) — never a neighbour's velocity, which
the paper's whole point is that an agent cannot estimate over intermittent links.

All functions take N agents at once (rows); an agent process passes N = 1. Shapes and
units are given per function; symbols follow the paper:

* Double integrator Ẍ = U (eq. 33): plain damping (eq. 34) and NADF (eqs. 35-36).
* Car-like UGV (eqs. 47-50): λc = (K1·|Uc|, K2·wrap(arg Uc − θ)), U = Q⁻¹(λc); and a
  gathering law for a car with a real steering stop (pure pursuit, reversing, a turning
  manoeuvre and a stop: :func:`car_gather_command`), beyond the paper.
* Point-mass aircraft (eqs. 57-64): the gradient law
  U̇ = K_u J_uᵀ [K_λ J_λᵀ (Uc − F(λ)) − Q(λ, U)], integrated.

The bodies' model functions (F, Q, the bicycle) come from :mod:`rdv.math.dynamics`, the
same ones the world integrates, so the controller's model and the simulated body are
one copy of each equation (a deliberate model mismatch is made by passing different
parameter objects).

Errata (the README's "Errata in the equations"), each checked here and explained where
it is applied: eq. 35's Heaviside sign (:func:`nadf_damping`), eq. 48's ω and φ
(:func:`car_inverse`), eq. 61's J_u (:func:`flight_jacobian_u`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdv.math.dynamics import (
    LAM_GAMMA,
    LAM_PSI,
    LAM_V,
    POSE_THETA,
    U_ETA,
    U_FN,
    U_FT,
    CarParams,
    PointMassAircraftParams,
    flight_rates,
    flight_velocity,
    wrap_angle_rad,
)

__all__ = [
    "AircraftGains",
    "CarGains",
    "CarGatherGains",
    "CarGatherState",
    "DoubleIntegratorGains",
    "aircraft_aim_velocity",
    "aircraft_control_rate",
    "aircraft_control_step",
    "aircraft_setpoints",
    "aircraft_trim",
    "car_command",
    "car_control",
    "car_gather_command",
    "car_inverse",
    "car_wheel_command",
    "double_integrator_control",
    "enu_psi_rad",
    "feasible_guidance",
    "flight_jacobian_lambda",
    "flight_jacobian_u",
    "loiter_radius_m",
    "min_turning_radius_m",
    "nadf_damping",
    "ned_course_rad",
    "ned_velocity_setpoint",
    "orbit_centres",
    "orbit_turn_rate",
]


def _rows(x: np.ndarray, name: str, width: int | None = None) -> tuple[np.ndarray, bool]:
    """x as float64 (N, W); also whether it was a single row (W,) to give back as such."""
    a = np.asarray(x, dtype=np.float64)
    single = a.ndim == 1
    a = a[None, :] if single else a
    if a.ndim != 2 or (width is not None and a.shape[1] != width):
        want = f"(N, {width})" if width is not None else "(N, M)"
        raise ValueError(f"{name} must have shape {want} or one row; got {np.shape(x)}")
    return a, single


def _positive(value: float, name: str, *, zero_ok: bool = False) -> None:
    ok = value >= 0.0 if zero_ok else value > 0.0
    if not (ok and math.isfinite(value)):
        raise ValueError(f"{name} must be finite and {'≥' if zero_ok else '>'} 0; got {value}")


# =========================================================================== double integrator


@dataclass(frozen=True)
class DoubleIntegratorGains:
    """Gains of eqs. 34-36 for Ẍ = U (unit mass).

    b           linear damping coefficient, 1/s (b > 0).
    Kd          NADF coefficient K_d, 1/s (0: plain damping, eq. 34).
    uc_min_mps  below this |Uc| the guidance has no usable direction (see nadf_damping).
    """

    b: float = 2.0
    Kd: float = 0.0
    uc_min_mps: float = 1e-9

    def __post_init__(self) -> None:
        _positive(self.b, "b", zero_ok=True)
        _positive(self.Kd, "Kd", zero_ok=True)
        _positive(self.uc_min_mps, "uc_min_mps")


def nadf_damping(vel_mps: np.ndarray, uc: np.ndarray, uc_min_mps: float = 1e-9
                 ) -> np.ndarray:
    """Un_i of eq. 35, the nonlinear anisotropic damping direction, (N, M) m/s.

    With û = Uc/|Uc| and s = ûᵀẊ:

        Un = (I − ûûᵀ)Ẋ + Φ(−s)·s·û  =  Ẋ − max(s, 0)·û.

    The first term is the part of Ẋ in the complement of Uc: in 2-D it is n nᵀẊ of
    eq. 35, and in M dimensions the projection onto the (M−1)-dimensional complement.
    The second term impedes motion *against* the guidance; motion along it is free.

    **Erratum (eq. 35, Heaviside sign).** The seed prints Φ(Ucᵀ Ẋ). That would add the
    damping K_d·s·û exactly when the agent moves *along* its guidance, so with K_d = 150
    the steady speed along Uc would be |Uc|/(b + K_d): 76 times slower than with b = 2
    alone, and everything else damped too — the agent would barely move. The text says
    NADF "selectively apply high motion impedance in the space orthogonal to Uc", eq. 36
    is claimed not to slow convergence at K_d = 150, and Fig. 22 shows paths almost those
    of single integrators: all three need the free direction to be *along* Uc, i.e.
    Φ(−Ucᵀ Ẋ). Either sign keeps Ẋᵀ Un ≥ 0 (eq. 43), so the proof of eq. 42 does not
    decide it; the physics does. (Φ(0) is irrelevant: the term is then zero.)

    **|Uc| → 0.** Below ``uc_min_mps`` no direction is favoured, so all motion counts as
    orthogonal to the guidance: Un = Ẋ (full damping b + K_d; the agent brakes to rest,
    as a single integrator stops when Uc = 0). Ẋᵀ Un = |Ẋ|² ≥ 0 still, so eq. 42 holds.
    Nothing divides by |Uc| below the threshold, so no NaN can appear.

    vel_mps Ẋ (N, M) or (M,), uc (N, M) or (M,); returns the same shape.
    """
    v, single = _rows(vel_mps, "vel_mps")
    u, _ = _rows(uc, "uc", v.shape[1])
    norm = np.sqrt((u * u).sum(axis=1, keepdims=True))
    usable = norm > uc_min_mps
    u_hat = np.where(usable, u / np.where(usable, norm, 1.0), 0.0)
    s = (u_hat * v).sum(axis=1, keepdims=True)
    un = v - np.maximum(s, 0.0) * u_hat
    return un[0] if single else un


def double_integrator_control(vel_mps: np.ndarray, uc: np.ndarray,
                              gains: DoubleIntegratorGains) -> np.ndarray:
    """Ud_i = Uc_i − b·Ẋ_i − K_d·Un_i (eq. 36; eq. 34 when K_d = 0), (N, M) m/s².

    vel_mps Ẋ_i (N, M) m/s (the agent's own velocity), uc Uc_i (N, M) m/s (its guidance;
    Uc is a velocity but enters as a force per unit mass with unit gain, as in eq. 34).
    Saturation and drift belong to the body (rdv.math.dynamics.double_integrator_step).
    """
    v, single = _rows(vel_mps, "vel_mps")
    u, _ = _rows(uc, "uc", v.shape[1])
    out = u - gains.b * v
    if gains.Kd > 0.0:
        out = out - gains.Kd * nadf_damping(v, u, gains.uc_min_mps)
    return out[0] if single else out


# =========================================================================== car-like UGV


@dataclass(frozen=True)
class CarGains:
    """Gains of eq. 50: vc = K1·|Uc| (K1 dimensionless: Uc is in m/s) and the commanded
    turn rate K2·wrap(arg Uc − θ) (K2 in 1/s). The paper asks K2 ≫ K1 (Prop. 7).

    uc_min_mps  below this |Uc|, arg Uc is undefined: the car holds its heading.
    """

    K1: float = 0.5
    K2: float = 4.0
    uc_min_mps: float = 1e-9

    def __post_init__(self) -> None:
        _positive(self.K1, "K1")
        _positive(self.K2, "K2")
        _positive(self.uc_min_mps, "uc_min_mps")


def car_command(pose: np.ndarray, uc: np.ndarray, gains: CarGains
                ) -> tuple[np.ndarray, np.ndarray]:
    """λc_i of eq. 50: commanded speed vc (N,) m/s and turn rate ωc (N,) rad/s.

    pose (N, 3) = (x, y, θ), uc (N, 2) m/s. vc = K1·|Uc| ≥ 0 (the car drives forward),
    ωc = K2·wrap(arg Uc − θ) with the difference wrapped to (−π, π], so the car turns
    the short way round.
    """
    P, _ = _rows(pose, "pose", 3)
    u, _ = _rows(uc, "uc", 2)
    norm = np.hypot(u[:, 0], u[:, 1])
    err = wrap_angle_rad(np.arctan2(u[:, 1], u[:, 0]) - P[:, POSE_THETA])
    err = np.where(norm > gains.uc_min_mps, err, 0.0)
    return gains.K1 * norm, gains.K2 * err


def car_inverse(v_mps: np.ndarray, omega_radps: np.ndarray, model: CarParams
                ) -> tuple[np.ndarray, np.ndarray]:
    """U = Q⁻¹(λ) (eq. 49): rear-wheel speed ω_h (N,) rad/s and steering φ (N,) rad.

    **Erratum (eq. 48).** The printed ω = r·Ln·ω_h·tan φ is not dimensionally consistent
    (m·rad/s); the kinematic bicycle gives ω = v·tan φ / Ln (rdv.math.dynamics.car_rates).
    Its inverse is ω_h = v/r and tan φ = Ln·ω / v, i.e. φ = atan2(Ln·ω, v). (The printed
    φ = atan(Δθ / (Ln·vc/r)) inherits the same slip.) atan2 with v ≥ 0 gives
    φ ∈ [−π/2, π/2] and no division by v: at v = 0 a turn demand saturates the steering.
    φ is then limited to the model's steering stop, and ω_h to its wheel-speed limit, so
    at low speed the achievable turn rate v·tan φ_max / Ln is less than asked.
    """
    v = np.asarray(v_mps, dtype=np.float64)
    w = np.asarray(omega_radps, dtype=np.float64)
    wheel = v / model.wheel_radius_m
    if model.max_wheel_speed_radps is not None:
        wheel = np.clip(wheel, -model.max_wheel_speed_radps, model.max_wheel_speed_radps)
    phi = np.clip(np.arctan2(model.wheelbase_m * w, v), -model.max_steer_rad,
                  model.max_steer_rad)
    return wheel, phi


def car_control(pose: np.ndarray, uc: np.ndarray, gains: CarGains, model: CarParams
                ) -> tuple[np.ndarray, np.ndarray]:
    """Ud_i = Q⁻¹(λc_i) (eqs. 49-50): (ω_h (N,) rad/s, φ (N,) rad) from pose and Uc."""
    v, w = car_command(pose, uc, gains)
    return car_inverse(v, w, model)


# --------------------------------------------------------------------------- car: gathering law


@dataclass(frozen=True)
class CarGatherGains:
    """Gains of the gathering car law (:func:`car_gather_command`).

    K1, K2        as in eq. 50: speed K1·|Uc| (dimensionless), turn rate K2·(heading
                  error) (1/s), here of the axis the car pursues with (nose or tail).
    lookahead_s   τ: the car steers for the point T = X + τ·Uc (with eq. 4's gain a and
                  L = 1, τ = 1/a puts T on the neighbour followed), s.
    stop_m        the car stands still while |T − X| = τ|Uc| ≤ this, m. None: 2·R_min,
                  the turning circle's diameter (a target farther than that is never
                  inside a turning circle: the car never manoeuvres, and stops that far
                  from its target).
    hysteresis    relative margin before a mode flips back (stop → drive, manoeuvre →
                  pursuit), so a target on a boundary does not make the car dither.
    uc_min_mps    below this |Uc| the guidance has no direction: the car stands still.
    """

    K1: float = 0.5
    K2: float = 4.0
    lookahead_s: float = 1.0
    stop_m: float | None = 0.1
    hysteresis: float = 0.2
    uc_min_mps: float = 1e-9

    def __post_init__(self) -> None:
        _positive(self.K1, "K1")
        _positive(self.K2, "K2")
        _positive(self.lookahead_s, "lookahead_s")
        if self.stop_m is not None:
            _positive(self.stop_m, "stop_m", zero_ok=True)
        _positive(self.hysteresis, "hysteresis", zero_ok=True)
        _positive(self.uc_min_mps, "uc_min_mps")

    def stop_radius_m(self, model: CarParams) -> float:
        return 2.0 * min_turning_radius_m(model) if self.stop_m is None else self.stop_m


@dataclass(frozen=True)
class CarGatherState:
    """The gathering law's modes, one row per car: ``direction`` +1 forward / −1 reverse
    (the way it pursues), ``turning`` in the turning manoeuvre (the target inside a
    turning circle, or the way blocked by a neighbour), ``stopped`` standing."""

    direction: np.ndarray
    turning: np.ndarray
    stopped: np.ndarray
    blocked: np.ndarray | None = None


# Pursuit slows with the heading error e of its axis, |v| = K1·|Uc|·max(cos e, this), but
# never to 0: a car that does not move cannot turn.
_SPEED_FLOOR = 0.2
# Near e = ±90° the car keeps the way (forward or reverse) it already pursues in.
_FLIP_COS = math.sin(math.radians(10.0))


def min_turning_radius_m(model: CarParams) -> float:
    """R_min = Ln / tan φ_max: the tightest circle the rear axle can drive, m."""
    return model.wheelbase_m / math.tan(model.max_steer_rad)


def car_gather_command(pose: np.ndarray, uc: np.ndarray, gains: CarGatherGains,
                       model: CarParams, state: CarGatherState | None = None,
                       speed_limits: tuple[np.ndarray, np.ndarray] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, CarGatherState]:
    """A car law that gathers with a real steering stop: signed speed v (N,) m/s,
    steering φ (N,) rad and the next modes, from pose (N, 3) and guidance Uc (N, 2).

    Why the printed law (eqs. 49-50) circles. It drives forward at K1·|Uc| whatever the
    heading error and asks for a turn rate K2·Δθ, which a steering stop caps at
    v·tan φ_max / Ln: the car can turn no tighter than R_min = Ln / tan φ_max. A target
    within 2·R_min·|sin e| of the car (e = arg Uc − θ) lies inside one of its two turning
    circles, and a car that keeps driving forward can never point at it: it orbits it.
    Five cars on the Fig. 19 cycle settle into a polygon of circumradius about R_min,
    turning at full lock, each chasing the next round the circle for ever. Prop. 7
    assumes θ ≈ arg Uc is reachable, i.e. unbounded steering. And no smooth static
    feedback can bring a car to rest at a point with a chosen heading (Brockett's
    condition fails for the bicycle): a car can be brought near a point and to rest,
    with whatever heading it has, which is gathering within a radius.

    The law steers for T = X + τ·Uc, d = τ|Uc| away, with the axis (nose or tail) whose
    heading error e_a is smaller (forward when cos e > 0, in reverse when T is behind):

    * **stop** while d ≤ stop_m: v = 0, φ = 0;
    * **manoeuvre** while T is inside a turning circle (d < 2·R_min·|sin e|, possible only
      with stop_m < 2·R_min): the car drives *away* from T at full lock, steered so that
      its pursuing axis swings towards T, until T leaves the circle (a three-point
      turn's first leg);
    * **pursuit** otherwise: eq. 50 on the pursuing axis, turn rate K2·e_a (capped by the
      steering stop), at |v| = K1·|Uc|·max(cos e_a, 0.2), slower the more the axis is off.
      T outside both turning circles can be faced by turning no tighter than R_min, so
      pursuit ends pointing at T (a turn, then straight).

    With ``speed_limits`` (lo (N,), hi (N,)) m/s, the speeds along the heading that keep
    the separation barrier (:func:`rdv.math.separation.safe_speeds`), the speed is kept
    within them, and a car whose way is **blocked** (a neighbour ahead lets it have
    less than half the pursuit speed) manoeuvres the other way, at full lock towards T,
    until that way lets it have the whole pursuit speed: it backs off and turns round
    the neighbour instead of waiting nose to nose.

    Why not pure pursuit (the arc through X and T tangent to the car, κ = 2 sin e/d):
    in a regular polygon of cars on the Fig. 19 cycle that arc *is* the circumcircle, so
    the polygon just rotates. Turning faster than the arc (K2 ≫ K1, as Prop. 7 asks)
    cuts the chords and shrinks it. With the priority protocol a stopped car is close to
    its first priority neighbour: with stop_m < ε and τ = 1/a (L = 1, no separation)
    that neighbour lies inside β_i, so every other agent does too (eq. 3 puts the agents
    outside β_i first): a swarm of stopped cars lies within ε of each of them.
    """
    P, _ = _rows(pose, "pose", 3)
    u, _ = _rows(uc, "uc", 2)
    n = P.shape[0]
    h = gains.hysteresis
    norm = np.hypot(u[:, 0], u[:, 1])
    d = gains.lookahead_s * norm
    e = wrap_angle_rad(np.arctan2(u[:, 1], u[:, 0]) - P[:, POSE_THETA])
    cos_e = np.cos(e)
    if state is None:
        state = CarGatherState(direction=np.where(cos_e < 0.0, -1.0, 1.0),
                               turning=np.zeros(n, dtype=bool), stopped=np.zeros(n, dtype=bool))
    stop = gains.stop_radius_m(model)
    stopped = (norm <= gains.uc_min_mps) | np.where(state.stopped, d <= stop * (1.0 + h),
                                                     d <= stop)
    need = 2.0 * min_turning_radius_m(model) * np.abs(np.sin(e))
    turning = np.where(state.turning, d < need * (1.0 + h), d < need) & ~stopped
    direction = np.where(cos_e > _FLIP_COS, 1.0,
                         np.where(cos_e < -_FLIP_COS, -1.0, state.direction))
    e_axis = np.where(direction > 0.0, e, wrap_angle_rad(e - math.pi))
    speed = gains.K1 * norm
    pursue = speed * np.maximum(np.cos(e_axis), _SPEED_FLOOR)
    blocked = np.zeros(n, dtype=bool)
    if speed_limits is not None:
        lo, hi = (np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)) for x in speed_limits)
        room = np.where(direction > 0.0, hi, -lo)           # along the pursuing way
        was = state.blocked if state.blocked is not None else blocked
        blocked = ~stopped & ~turning & np.where(was, room < pursue, room < 0.5 * pursue)
    away = turning | blocked
    phi_pursue = np.arctan2(model.wheelbase_m * gains.K2 * e_axis * direction, pursue)
    phi_turn = -direction * np.sign(e_axis) * model.max_steer_rad
    v = np.where(away, -direction * speed, direction * pursue)
    phi = np.where(away, phi_turn, phi_pursue)
    v = np.where(stopped, 0.0, v)
    if speed_limits is not None:
        v = np.clip(v, lo, hi)
    phi = np.clip(np.where(stopped, 0.0, phi), -model.max_steer_rad, model.max_steer_rad)
    return v, phi, CarGatherState(direction=direction, turning=turning, stopped=stopped,
                                  blocked=blocked)


def car_wheel_command(v_mps: np.ndarray, steer_rad: np.ndarray, model: CarParams
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(ω_h (N,) rad/s, φ (N,) rad) for a signed speed v and a steering angle: ω_h = v/r
    within the wheel-speed limit, φ within the steering stop."""
    wheel = np.asarray(v_mps, dtype=np.float64) / model.wheel_radius_m
    if model.max_wheel_speed_radps is not None:
        wheel = np.clip(wheel, -model.max_wheel_speed_radps, model.max_wheel_speed_radps)
    return wheel, np.clip(np.asarray(steer_rad, dtype=np.float64), -model.max_steer_rad,
                          model.max_steer_rad)


# =========================================================================== point-mass aircraft


@dataclass(frozen=True)
class AircraftGains:
    """Gains and limits of the gradient law (eqs. 61-64) for the aircraft of eq. 58.

    K_u, K_lambda   positive gains, scalar or one per component: K_u per component of
                    U = (F_T, F_N, η), K_λ per component of λ = (v, γ, ψ). The paper's
                    positive constants are the scalar case; a positive diagonal is the
                    same gradient law in rescaled coordinates (U' = S·U), still a descent
                    direction, and it is needed because the components of U and λ carry
                    different units (N, N, rad; m/s, rad, rad).
                    Units: K_λ,v in 1/s; K_λ,γ and K_λ,ψ in rad²·s/m² (J_λ's angular
                    columns carry v). K_u,FT in N²·s/m, etc. (whatever makes U̇ in U/s).
    v_min_mps, v_max_mps  airspeed limits: the guidance is made feasible first
                    (:func:`feasible_guidance`), so the speed asked for stays inside them.
    bank_max_rad    |η| ≤ η_max.
    climb_max_rad   |γ| asked for stays ≤ this.
    thrust_min_N, thrust_max_N   limits of F_T (thrust minus drag, may be negative).
    normal_max_N    0 ≤ F_N ≤ this (lift plus thrust normal component).

    The integrated U is clamped to these limits after every step, which is also the
    anti-windup of the integrator of eq. 62.
    """

    K_u: float | tuple[float, float, float] = (200.0, 3.0e5, 30.0)
    K_lambda: float | tuple[float, float, float] = (0.5, 1.0e-3, 1.0e-3)
    v_min_mps: float = 15.0
    v_max_mps: float = 35.0
    bank_max_rad: float = math.radians(45.0)
    climb_max_rad: float = math.radians(15.0)
    thrust_min_N: float = -30.0
    thrust_max_N: float = 60.0
    normal_max_N: float = 300.0

    def __post_init__(self) -> None:
        for name in ("K_u", "K_lambda"):
            g = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), (3,))
            if not (np.isfinite(g).all() and (g > 0.0).all()):
                raise ValueError(f"{name} must be > 0 (scalar or 3 values); got "
                                 f"{getattr(self, name)}")
        _positive(self.v_min_mps, "v_min_mps")
        if not self.v_max_mps > self.v_min_mps:
            raise ValueError(f"v_max_mps must exceed v_min_mps; got {self.v_max_mps}")
        if not 0.0 < self.bank_max_rad < math.pi / 2:
            raise ValueError(f"bank_max_rad must be in (0, π/2); got {self.bank_max_rad}")
        if not 0.0 < self.climb_max_rad < math.pi / 2:
            raise ValueError(f"climb_max_rad must be in (0, π/2); got {self.climb_max_rad}")
        if not self.thrust_max_N > self.thrust_min_N:
            raise ValueError("thrust_max_N must exceed thrust_min_N")
        _positive(self.normal_max_N, "normal_max_N")

    def k_u(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.K_u, dtype=np.float64), (3,))

    def k_lambda(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.K_lambda, dtype=np.float64), (3,))


def aircraft_trim(lam: np.ndarray, model: PointMassAircraftParams) -> np.ndarray:
    """U (N, 3) that holds λ (N, 3) steady in wings-level flight: λ̇ = Q(λ, U) = 0.

    F_T = m g sin γ, F_N = m g cos γ, η = 0. A natural initial value for eq. 62.
    """
    L, _ = _rows(lam, "lam", 3)
    mg = model.mass_kg * model.g_mps2
    U = np.zeros_like(L)
    U[:, U_FT] = mg * np.sin(L[:, LAM_GAMMA])
    U[:, U_FN] = mg * np.cos(L[:, LAM_GAMMA])
    return U


def feasible_guidance(lam: np.ndarray, uc: np.ndarray, gains: AircraftGains) -> np.ndarray:
    """The nearest velocity the aircraft can fly to Uc (N, 3) m/s, given λ (N, 3).

    A fixed-wing aircraft cannot hover: |Uc| is brought into [v_min, v_max], and the
    climb angle of Uc into ±climb_max, keeping its heading. When |Uc| is (nearly) zero
    the guidance has no direction; the aircraft then keeps its present course at v_min.
    This is what "where feasible" means in the tests: for feasible Uc this is Uc itself.
    """
    L, _ = _rows(lam, "lam", 3)
    u, _ = _rows(uc, "uc", 3)
    norm = np.sqrt((u * u).sum(axis=1))
    own = flight_velocity(L)
    own_dir = own / np.maximum(np.sqrt((own * own).sum(axis=1, keepdims=True)), 1e-300)
    tiny = norm <= 1e-9
    direction = np.where(tiny[:, None], own_dir, u / np.where(tiny, 1.0, norm)[:, None])
    horiz = np.hypot(direction[:, 0], direction[:, 1])
    climb = np.clip(np.arctan2(direction[:, 2], horiz), -gains.climb_max_rad,
                    gains.climb_max_rad)
    heading = np.where(horiz > 1e-12, np.arctan2(direction[:, 1], direction[:, 0]),
                       L[:, LAM_PSI])
    speed = np.clip(norm, gains.v_min_mps, gains.v_max_mps)
    return flight_velocity(np.stack([speed, climb, heading], axis=1))


def flight_jacobian_lambda(lam: np.ndarray) -> np.ndarray:
    """J_λ = ∂F(λ)/∂λ (N, 3, 3): row = component of Ẋ, column = (v, γ, ψ)."""
    v, g, p = lam[:, LAM_V], lam[:, LAM_GAMMA], lam[:, LAM_PSI]
    cg, sg, cp, sp = np.cos(g), np.sin(g), np.cos(p), np.sin(p)
    J = np.empty((lam.shape[0], 3, 3))
    J[:, :, LAM_V] = np.stack([cg * cp, cg * sp, sg], axis=1)
    J[:, :, LAM_GAMMA] = np.stack([-v * sg * cp, -v * sg * sp, v * cg], axis=1)
    J[:, :, LAM_PSI] = np.stack([-v * cg * sp, v * cg * cp, np.zeros_like(v)], axis=1)
    return J


def flight_jacobian_u(lam: np.ndarray, U: np.ndarray, model: PointMassAircraftParams
                      ) -> np.ndarray:
    """J_u = ∂Q(λ, U)/∂U (N, 3, 3): row = component of λ̇, column = (F_T, F_N, η).

    **Erratum (eq. 61).** The seed prints J_u = ∂F(λ, U)/∂U, but F(λ) (the kinematics
    Ẋ = F(λ)) does not depend on U at all, so that Jacobian is identically zero and the
    law would never move U. The bracket of eq. 61, K_λ J_λᵀ(Uc − F) − Q(λ, U), is an
    error in λ̇ (a desired λ̇ minus the actual one); the gradient of ½|error|² with
    respect to U is −J_uᵀ·error with J_u = ∂Q/∂U, which is what U̇ follows.
    """
    m = model.mass_kg
    v, gam = lam[:, LAM_V], lam[:, LAM_GAMMA]
    fn, eta = U[:, U_FN], U[:, U_ETA]
    ce, se, cg = np.cos(eta), np.sin(eta), np.cos(gam)
    J = np.zeros((lam.shape[0], 3, 3))
    J[:, LAM_V, U_FT] = 1.0 / m
    J[:, LAM_GAMMA, U_FN] = ce / (m * v)
    J[:, LAM_GAMMA, U_ETA] = -fn * se / (m * v)
    J[:, LAM_PSI, U_FN] = se / (m * v * cg)
    J[:, LAM_PSI, U_ETA] = fn * ce / (m * v * cg)
    return J


def aircraft_control_rate(lam: np.ndarray, U: np.ndarray, uc: np.ndarray,
                          gains: AircraftGains, model: PointMassAircraftParams
                          ) -> np.ndarray:
    """U̇ of eq. 61/63 (N, 3): K_u J_uᵀ [K_λ J_λᵀ (Uc* − F(λ)) − Q(λ, U)].

    lam λ = (v, γ, ψ) (N, 3) of this agent, U its present (F_T, F_N, η) (N, 3), uc its
    guidance (N, 3) m/s. Uc* = feasible_guidance(λ, Uc). The inner bracket is the λ̇
    that descends ½|Uc* − F(λ)|², minus the λ̇ that U produces; U̇ descends the square
    of that mismatch. The speed part of the desired λ̇ is kept inside the airspeed
    envelope: the along-track target ê·Uc* is clipped to [v_min, v_max], so turning the
    aircraft round (Uc* behind it) never asks it to slow below v_min.
    """
    L, _ = _rows(lam, "lam", 3)
    Um, _ = _rows(U, "U", 3)
    target = feasible_guidance(L, uc, gains)
    J_lam = flight_jacobian_lambda(L)
    grad = np.einsum("nij,ni->nj", J_lam, target - flight_velocity(L))
    # Speed row: J_λ[:, :, v] is the unit velocity ê, so grad_v = ê·Uc* − v.
    along = np.clip(grad[:, LAM_V] + L[:, LAM_V], gains.v_min_mps, gains.v_max_mps)
    grad[:, LAM_V] = along - L[:, LAM_V]
    lam_dot_wanted = gains.k_lambda() * grad
    mismatch = lam_dot_wanted - flight_rates(L, Um, model)
    return gains.k_u() * np.einsum("nij,ni->nj", flight_jacobian_u(L, Um, model), mismatch)


def _clamp_input(U: np.ndarray, gains: AircraftGains) -> np.ndarray:
    out = U.copy()
    out[:, U_FT] = np.clip(U[:, U_FT], gains.thrust_min_N, gains.thrust_max_N)
    out[:, U_FN] = np.clip(U[:, U_FN], 0.0, gains.normal_max_N)
    out[:, U_ETA] = np.clip(U[:, U_ETA], -gains.bank_max_rad, gains.bank_max_rad)
    return out


def aircraft_control_step(lam: np.ndarray, U: np.ndarray, uc: np.ndarray, dt_s: float,
                          gains: AircraftGains, model: PointMassAircraftParams
                          ) -> np.ndarray:
    """U(t + dt) = clamp(U + dt·U̇) (eqs. 62/64, the integral by forward Euler), (N, 3).

    The controller's state is U itself; the caller keeps it between steps (start it at
    :func:`aircraft_trim`). The clamp enforces the thrust, normal-force and bank limits.
    """
    Um, single = _rows(U, "U", 3)
    out = _clamp_input(Um + dt_s * aircraft_control_rate(lam, Um, uc, gains, model), gains)
    return out[0] if single else out


# =========================================================================== fixed-wing rendezvous
#
# A fixed-wing aircraft cannot stop at the rendezvous point: it orbits it. The guidance
# of eq. 4 is therefore run on each aircraft's *orbit centre* o = X + R·left(v̂) (the
# centre of the circle of radius R it would fly turning left now), which any agent can
# compute from a beacon (position and velocity) alone. The orbit centre moves as
#
#     ȯ = (v_h − R·ψ̇)·ê,     ê = (cos ψ, sin ψ),  v_h = v cos γ,
#
# so turning left at ψ̇ = v_h/R holds it still (the loiter), flying straight moves it at
# v_h along the heading. :func:`orbit_turn_rate` moves it by the part of Uc along the
# heading (never against Uc), loitering otherwise, so that the loiter is what is left
# when Uc vanishes at the rendezvous. The turn rate is then made a
# velocity demand for the gradient law (eqs. 61-64, :func:`aircraft_aim_velocity`), whose
# U = (F_T, F_N, η) gives the speed, flight-path and bank setpoints
# (:func:`aircraft_setpoints`).


def loiter_radius_m(speed_mps: float, bank_rad: float, g_mps2: float = 9.81) -> float:
    """The tightest steady level turn at ``speed_mps`` and bank ``bank_rad``: R = v²/(g tan φ).

    A coordinated level turn has ψ̇ = g tan φ / v, hence radius v/ψ̇. An orbit of radius
    R ≥ this needs a bank ≤ φ. Raises ValueError outside 0 < φ < π/2 or v ≤ 0.
    """
    if not (speed_mps > 0.0 and math.isfinite(speed_mps)):
        raise ValueError(f"speed_mps must be > 0; got {speed_mps}")
    if not 0.0 < bank_rad < math.pi / 2:
        raise ValueError(f"bank_rad must be in (0, π/2); got {bank_rad}")
    return speed_mps * speed_mps / (g_mps2 * math.tan(bank_rad))


def orbit_centres(position_m: np.ndarray, velocity_mps: np.ndarray, radius_m: float
                  ) -> np.ndarray:
    """o = X + R·left(v̂) in the horizontal plane, (N, 3) m with z = 0 (ENU).

    position_m (N, 2 or 3), velocity_mps (N, 2 or 3). left(v̂) = (−v̂_y, v̂_x) is the unit
    normal to the left of the horizontal velocity: the centre of a counter-clockwise
    (left, positive ψ̇ in ENU) orbit of radius R. With no horizontal velocity (< 1e-6
    m/s) the direction is undefined and o = X (horizontal). z is zeroed: altitudes are
    held apart by the scenario, and the rendezvous is in the horizontal plane.
    """
    P, single = _rows(position_m, "position_m")
    V, _ = _rows(velocity_mps, "velocity_mps", P.shape[1])
    if P.shape[1] < 2:
        raise ValueError("orbit centres need at least two dimensions")
    vx, vy = V[:, 0], V[:, 1]
    vh = np.hypot(vx, vy)
    ok = vh > 1e-6
    scale = np.where(ok, radius_m / np.where(ok, vh, 1.0), 0.0)
    out = np.zeros((P.shape[0], 3))
    out[:, 0] = P[:, 0] - scale * vy
    out[:, 1] = P[:, 1] + scale * vx
    return out[0] if single else out


def orbit_turn_rate(lam: np.ndarray, uc_xy: np.ndarray, radius_m: float, heading_gain_per_s: float,
                    turn_rate_max_rps: float) -> np.ndarray:
    """ψ̇ demand (N,) rad/s (ENU, positive = left) that moves the orbit centre along Uc.

    lam λ = (v, γ, ψ) (N, 3); uc_xy the horizontal guidance of the orbit centre (N, 2)
    m/s. With v_h = v cos γ, ê the heading and û = Uc/|Uc|:

        s  = clip(Uc·ê, 0, v_h)                 the speed the orbit centre may move at
        w  = clip(|Uc|/v_h − 1, 0, 1)           1 far away, 0 from |Uc| ≤ v_h
        ψ̇ = (v_h − s)/R + w·k_ψ·(ê × û)        limited to ±turn_rate_max

    Near (w = 0) the orbit centre moves as ȯ = (v_h − Rψ̇)ê = s·ê, so ȯ·Uc = s·(ê·Uc)
    ≥ 0: it never moves against its guidance, and moves at Uc·ê when the heading is
    within 90° of Uc, while the loiter (ψ̇ = v_h/R, ȯ = 0) turns the heading round
    towards Uc otherwise (at Uc = 0 it is the loiter). Far away (w = 1) the cross term
    also steers the heading onto Uc the short way. That term must vanish before the
    orbit centres are within R of each other, where steering at a point that turns
    with the aircraft is a trap: with eq. 4 gains a this needs a·R < v_h, i.e. gains
    below v/R (0.11 /s for a C172 at 50 m/s and R = 440 m).
    """
    L, single = _rows(lam, "lam", 3)
    u, _ = _rows(uc_xy, "uc_xy", 2)
    vh = np.maximum(L[:, LAM_V] * np.cos(L[:, LAM_GAMMA]), 1e-6)
    cp, sp = np.cos(L[:, LAM_PSI]), np.sin(L[:, LAM_PSI])
    norm = np.hypot(u[:, 0], u[:, 1])
    s = np.clip(u[:, 0] * cp + u[:, 1] * sp, 0.0, vh)
    w = np.clip(norm / vh - 1.0, 0.0, 1.0)
    cross = np.where(norm > 1e-9, (cp * u[:, 1] - sp * u[:, 0]) / np.maximum(norm, 1e-300),
                     0.0)
    rate = (vh - s) / radius_m + w * heading_gain_per_s * cross
    out = np.clip(rate, -turn_rate_max_rps, turn_rate_max_rps)
    return out[0] if single else out


def aircraft_aim_velocity(lam: np.ndarray, turn_rate_rps: np.ndarray, speed_mps: np.ndarray,
                          gamma_rad: np.ndarray, gains: AircraftGains) -> np.ndarray:
    """The velocity Uc (N, 3) m/s to hand to the gradient law so that it asks for ψ̇.

    The ψ row of eq. 61 wants ψ̇ = K_λ,ψ·(J_λᵀ(Uc − F))_ψ = K_λ,ψ·v cos γ·|Uc| cos γ_c ·
    sin(ψ_c − ψ). The aim is |Uc| = speed, flight-path γ_c = gamma, and heading ψ_c =
    ψ + Δψ with sin Δψ = ψ̇ / (K_λ,ψ v cos γ |Uc| cos γ_c) (|Δψ| ≤ π/2): exactly the
    inverse of that row. lam (N, 3); turn_rate, speed, gamma (N,) or scalars.
    """
    L, single = _rows(lam, "lam", 3)
    n = L.shape[0]
    rate = np.broadcast_to(np.asarray(turn_rate_rps, dtype=np.float64), (n,))
    speed = np.broadcast_to(np.asarray(speed_mps, dtype=np.float64), (n,))
    gam = np.broadcast_to(np.asarray(gamma_rad, dtype=np.float64), (n,))
    k_psi = gains.k_lambda()[LAM_PSI]
    denom = k_psi * np.maximum(L[:, LAM_V] * np.cos(L[:, LAM_GAMMA]), 1e-6) * speed * np.cos(gam)
    dpsi = np.arcsin(np.clip(rate / np.maximum(denom, 1e-12), -1.0, 1.0))
    out = flight_velocity(np.stack([speed, gam, L[:, LAM_PSI] + dpsi], axis=1))
    return out[0] if single else out


def aircraft_setpoints(lam: np.ndarray, U: np.ndarray, model: PointMassAircraftParams,
                       horizon_s: float) -> np.ndarray:
    """Speed, flight-path and turn setpoints from U = (F_T, F_N, η): (N, 4).

    Columns: v_cmd m/s = v + T·v̇, γ_cmd rad = γ + T·γ̇, ψ̇_cmd rad/s, η rad, where
    λ̇ = Q(λ, U) (eq. 58) and T = horizon_s is how far ahead the setpoint looks (the
    inner loops reach it in about that time). ψ̇_cmd is the turn rate U produces, the
    coordinated turn of bank η (F_N sin η /(m v cos γ) = g tan η / v in a level turn).
    Angles in ENU: η > 0 banks left (counter-clockwise).
    """
    L, single = _rows(lam, "lam", 3)
    Um, _ = _rows(U, "U", 3)
    rates = flight_rates(L, Um, model)
    out = np.stack([L[:, LAM_V] + horizon_s * rates[:, LAM_V],
                    L[:, LAM_GAMMA] + horizon_s * rates[:, LAM_GAMMA],
                    rates[:, LAM_PSI], Um[:, U_ETA]], axis=1)
    return out[0] if single else out


def ned_course_rad(psi_enu_rad: float) -> float:
    """Course/heading clockwise from north (NED) of an ENU angle ψ (counter-clockwise from
    east): π/2 − ψ, wrapped to (−π, π]."""
    return float(wrap_angle_rad(np.asarray(math.pi / 2 - psi_enu_rad)))


def enu_psi_rad(course_ned_rad: float) -> float:
    """The inverse of :func:`ned_course_rad`: ψ = π/2 − course, wrapped to (−π, π]."""
    return float(wrap_angle_rad(np.asarray(math.pi / 2 - course_ned_rad)))


def ned_velocity_setpoint(speed_mps: float, gamma_rad: float, psi_enu_rad: float
                          ) -> tuple[float, float, float]:
    """(v_north, v_east, v_down) m/s of a flight at speed, flight-path γ (up positive) and
    ENU heading ψ: the velocity of F(λ) (eq. 58) re-expressed in NED."""
    ch = speed_mps * math.cos(gamma_rad)
    return ch * math.sin(psi_enu_rad), ch * math.cos(psi_enu_rad), -speed_mps * math.sin(gamma_rad)
