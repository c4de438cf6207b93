"""The bridge's inner loops: flight envelope, outer hold loops, and the surface autopilot.

Pure functions over explicit state (no I/O, no JSBSim): every controller is a frozen
gains dataclass, a small ``NamedTuple`` state, and a step function
``step(gains, ..., loop_state, aircraft_state, target, dt_s) -> (loop_state', output)``.

Layers, outermost first:

1. **Outer hold loops** turn a goal into attitude/flight-path targets:
   :func:`course_hold_bank` (course → bank, with an optional turn-rate feed-forward) and
   :func:`altitude_hold_gamma` (altitude → flight-path angle).
2. **Envelope** (:func:`apply_envelope`): bank ≤ 45° and less when slow (the stall speed
   grows as √n in a turn), airspeed target ≥ a margin above stall, pitch and
   flight-path limits, and a stall guard that lowers the nose when the airspeed decays
   below the margin whatever the target asked.
3. **Surface autopilot** (:func:`surface_autopilot_step`, used with JSBSim):
   roll (bank) PID on the ailerons, pitch PID on the elevator with a flight-path-angle
   loop around it, airspeed PI on the throttle, and a yaw damper with turn coordination
   on the rudder.

Sign conventions are those of :mod:`rdv.uav_bridge.state` (roll right +, pitch up +, yaw
clockwise +; JSBSim's +elevator is nose down, +rudder nose left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from rdv.uav_bridge.state import AircraftState, FlightTarget, SurfaceCommand

__all__ = [
    "G_MPS2",
    "J3CUB_ENVELOPE",
    "Envelope",
    "SurfaceGains",
    "SurfaceLoopState",
    "Trim",
    "altitude_hold_gamma",
    "apply_envelope",
    "bank_limit_rad",
    "clamp",
    "course_hold_bank",
    "speed_limits_mps",
    "surface_autopilot_step",
    "wrap_pi",
]

G_MPS2 = 9.80665


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def wrap_pi(a: float) -> float:
    """Wrap an angle to (−π, π]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


# --------------------------------------------------------------------------- envelope


@dataclass(frozen=True, slots=True)
class Envelope:
    """Flight envelope of one airframe (defaults: Cessna 172, flaps up).

    stall_eas_mps      1-g stall speed, equivalent airspeed (C172: 48 KCAS ≈ 24.7 m/s).
    speed_margin       the slowest airspeed target is speed_margin × stall (1.3 = Vref-ish).
    bank_margin        bank is limited so that bank_margin × stall × √n ≤ EAS, n = 1/cos φ.
    max_eas_mps        fastest airspeed target (C172 full power in level flight ≈ 55 m/s EAS).
    bank_max_rad       absolute bank limit (45°).
    pitch_*, gamma_*   attitude and flight-path limits.
    stall_guard_rad_per_mps  nose-down authority per m/s below the slowest target.
    """

    stall_eas_mps: float = 24.7
    speed_margin: float = 1.3
    bank_margin: float = 1.2
    max_eas_mps: float = 56.0
    bank_max_rad: float = math.radians(45.0)
    pitch_min_rad: float = math.radians(-15.0)
    pitch_max_rad: float = math.radians(15.0)
    gamma_min_rad: float = math.radians(-10.0)
    gamma_max_rad: float = math.radians(10.0)
    stall_guard_rad_per_mps: float = math.radians(2.0)

    @property
    def min_eas_mps(self) -> float:
        return self.speed_margin * self.stall_eas_mps


# J3Cub: JSBSim's Piper Cub, a small aircraft in the speed range of ArduPilot's SITL plane
# (AIRSPEED_CRUISE 22 m/s in its plane.parm), so that one scenario flies on both. Its
# stall: W = 967 lb (4302 N), S = 178.5 ft² (16.6 m²) and CLmax ≈ 1.65 (its lift table,
# USA-35B) give Vs ≈ 16 m/s EAS, so its slowest target is 1.3 Vs = 20.8 m/s; full power
# holds about 7° of climb at 22-26 m/s and a level turn up to about 35° of bank (its 65 hp
# against the induced drag of n = 1/cos φ); faster than 32 m/s is not asked.
J3CUB_ENVELOPE = Envelope(stall_eas_mps=16.0, max_eas_mps=32.0, bank_max_rad=math.radians(35.0),
                          gamma_max_rad=math.radians(7.0),
                          stall_guard_rad_per_mps=math.radians(5.0))


def bank_limit_rad(env: Envelope, eas_mps: float) -> float:
    """Largest bank at this equivalent airspeed: ≤ 45° and keeping the stall margin.

    In a level turn n = 1/cos φ and the stall speed is Vs·√n; requiring
    bank_margin·Vs·√n ≤ EAS gives cos φ ≥ (bank_margin·Vs/EAS)².
    """
    ratio = env.bank_margin * env.stall_eas_mps / max(eas_mps, 1e-3)
    c = ratio * ratio
    if c >= 1.0:
        return 0.0
    return min(env.bank_max_rad, math.acos(c))


def speed_limits_mps(env: Envelope, eas_to_tas: float) -> tuple[float, float]:
    """(slowest, fastest) true-airspeed target at the current air density."""
    return env.min_eas_mps * eas_to_tas, env.max_eas_mps * eas_to_tas


def apply_envelope(env: Envelope, target: FlightTarget, s: AircraftState) -> FlightTarget:
    """The target clamped into the envelope at the aircraft's current state."""
    bank_max = bank_limit_rad(env, s.eas_mps)
    roll = clamp(target.roll_rad, -bank_max, bank_max)
    # Stall guard: below the slowest target airspeed the longitudinal ceiling drops.
    deficit = env.min_eas_mps - s.eas_mps
    guard = env.stall_guard_rad_per_mps * deficit if deficit > 0.0 else 0.0
    pitch = gamma = airspeed = throttle = None
    if target.pitch_rad is not None:
        pitch = clamp(target.pitch_rad, env.pitch_min_rad, env.pitch_max_rad - guard)
        pitch = max(pitch, env.pitch_min_rad)
    else:
        assert target.gamma_rad is not None
        gamma = clamp(target.gamma_rad, env.gamma_min_rad, env.gamma_max_rad - guard)
        gamma = max(gamma, env.gamma_min_rad)
    if target.airspeed_mps is not None:
        lo, hi = speed_limits_mps(env, s.eas_to_tas)
        airspeed = clamp(target.airspeed_mps, lo, hi)
    else:
        assert target.throttle is not None
        throttle = clamp(target.throttle, 0.0, 1.0)
    return FlightTarget(roll_rad=roll, pitch_rad=pitch, gamma_rad=gamma,
                        airspeed_mps=airspeed, throttle=throttle)


# --------------------------------------------------------------------------- outer loops


def course_hold_bank(course_cmd_rad: float, s: AircraftState, *, gain_per_s: float = 0.35,
                     turn_rate_ff_rps: float = 0.0, max_turn_rate_rps: float = 0.35) -> float:
    """Bank that turns the ground track towards ``course_cmd_rad``.

    Commanded turn rate ψ̇ = gain·wrap(χ_cmd − χ) + feed-forward, limited; the
    coordinated-turn bank for it is φ = atan(V·ψ̇/g). The envelope limits it further.
    """
    err = wrap_pi(course_cmd_rad - s.course_rad)
    rate = clamp(gain_per_s * err + turn_rate_ff_rps, -max_turn_rate_rps, max_turn_rate_rps)
    return math.atan(max(s.airspeed_mps, 1.0) * rate / G_MPS2)


def altitude_hold_gamma(alt_cmd_m: float, s: AircraftState, *, gain_per_s: float = 0.12,
                        climb_rate_max_mps: float = 3.0) -> float:
    """Flight-path angle that returns to ``alt_cmd_m``: ḣ = gain·Δh (limited), γ = asin(ḣ/V)."""
    climb = clamp(gain_per_s * (alt_cmd_m - s.alt_m), -climb_rate_max_mps, climb_rate_max_mps)
    return math.asin(clamp(climb / max(s.airspeed_mps, 1.0), -1.0, 1.0))


# --------------------------------------------------------------------------- surface autopilot


@dataclass(frozen=True, slots=True)
class Trim:
    """Trimmed surface and throttle positions found by the flight model at start."""

    aileron: float = 0.0
    elevator: float = 0.0
    rudder: float = 0.0
    throttle: float = 0.6


@dataclass(frozen=True, slots=True)
class SurfaceGains:
    """Gains of :func:`surface_autopilot_step` (per rad, per rad/s, per m/s; tuned on c172x).

    roll:   p_cmd = clamp(k_phi·e_φ, ±p_max);  aileron = trim + kp·(p_cmd − p) + ki·∫e_φ
            (the integral runs only within ±roll_i_band of the target: it trims out the
            propeller's moment and the overbanking of steep turns without winding up)
    pitch:  elevator = trim − (kp·e_θ + ki·∫e_θ − kd·(q − q_turn))   (+elevator = nose down)
    gamma:  θ_cmd = γ_cmd + α·cos φ + kp·e_γ + ki·∫e_γ
    speed:  throttle = trim + kp·e_V + ki·∫e_V + k_gamma·sin γ_cmd
    yaw:    rudder = trim + kr·(r − r_turn) + kbeta·β           (+rudder = nose left)
    """

    roll_k_phi: float = 2.0
    roll_rate_max_rps: float = math.radians(25.0)
    roll_kp: float = 2.5
    roll_ki: float = 3.0
    roll_i_band_rad: float = math.radians(1.5)
    pitch_kp: float = 3.0
    pitch_ki: float = 1.2
    pitch_kd: float = 0.6
    gamma_kp: float = 0.6
    gamma_ki: float = 0.25
    speed_kp: float = 0.15
    speed_ki: float = 0.02
    speed_k_gamma: float = 2.0
    yaw_kr: float = 1.0
    yaw_kbeta: float = -3.0
    integrator_limit: float = 0.4          # surface units (and rad for the γ loop)


class SurfaceLoopState(NamedTuple):
    """Integrators of the surface autopilot (explicit state)."""

    roll_i: float = 0.0
    pitch_i: float = 0.0
    gamma_i: float = 0.0
    speed_i: float = 0.0


def surface_autopilot_step(gains: SurfaceGains, env: Envelope, trim: Trim,
                           st: SurfaceLoopState, s: AircraftState, target: FlightTarget,
                           dt_s: float) -> tuple[SurfaceLoopState, SurfaceCommand]:
    """One step of the JSBSim inner loops: envelope, then surfaces and throttle."""
    g = gains
    t = apply_envelope(env, target, s)
    lim = g.integrator_limit
    v = max(s.airspeed_mps, 5.0)
    phi = s.roll_rad
    sphi, cphi = math.sin(phi), math.cos(phi)

    # Lateral: bank error → roll-rate command (limited) → ailerons, with an integrator on
    # the bank error for the propeller's rolling moment.
    e_roll = t.roll_rad - phi
    p_cmd = clamp(g.roll_k_phi * e_roll, -g.roll_rate_max_rps, g.roll_rate_max_rps)
    roll_i = st.roll_i
    if abs(e_roll) < g.roll_i_band_rad:    # integrate only near the target: no wind-up
        roll_i = clamp(roll_i + g.roll_ki * e_roll * dt_s, -lim, lim)
    aileron = trim.aileron + g.roll_kp * (p_cmd - s.roll_rate_rps) + roll_i

    # Directional: yaw damper about the coordinated-turn yaw rate, plus sideslip feedback.
    r_turn = G_MPS2 * sphi / v
    rudder = trim.rudder + g.yaw_kr * (s.yaw_rate_rps - r_turn) + g.yaw_kbeta * s.beta_rad

    # Longitudinal: flight-path loop (if asked) around the pitch loop.
    gamma_i = st.gamma_i
    if t.gamma_rad is not None:
        e_gamma = t.gamma_rad - s.flight_path_rad
        gamma_i = clamp(gamma_i + g.gamma_ki * e_gamma * dt_s, -lim, lim)
        theta_cmd = t.gamma_rad + s.alpha_rad * cphi + g.gamma_kp * e_gamma + gamma_i
        theta_cmd = clamp(theta_cmd, env.pitch_min_rad, env.pitch_max_rad)
        gamma_ff = t.gamma_rad
    else:
        assert t.pitch_rad is not None
        theta_cmd = t.pitch_rad
        gamma_ff = t.pitch_rad - s.alpha_rad
    e_pitch = theta_cmd - s.pitch_rad
    q_turn = G_MPS2 * sphi * sphi / max(cphi, 0.2) / v
    pitch_i = clamp(st.pitch_i + g.pitch_ki * e_pitch * dt_s, -lim, lim)
    elevator = trim.elevator - (g.pitch_kp * e_pitch + pitch_i
                                - g.pitch_kd * (s.pitch_rate_rps - q_turn))

    # Speed: throttle PI with a climb feed-forward, anti-windup by conditional integration.
    speed_i = st.speed_i
    if t.airspeed_mps is not None:
        e_v = t.airspeed_mps - s.airspeed_mps
        base = trim.throttle + g.speed_kp * e_v + g.speed_k_gamma * math.sin(gamma_ff)
        cand = clamp(speed_i + g.speed_ki * e_v * dt_s, -lim, lim)
        raw = base + cand
        if (raw <= 1.0 or e_v < 0.0) and (raw >= 0.0 or e_v > 0.0):
            speed_i = cand
        throttle = clamp(base + speed_i, 0.0, 1.0)
    else:
        assert t.throttle is not None
        throttle = t.throttle

    cmd = SurfaceCommand(aileron=clamp(aileron, -1.0, 1.0), elevator=clamp(elevator, -1.0, 1.0),
                         rudder=clamp(rudder, -1.0, 1.0), throttle=throttle)
    return SurfaceLoopState(roll_i, pitch_i, gamma_i, speed_i), cmd
