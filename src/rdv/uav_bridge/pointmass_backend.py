"""Point-mass flight model (paper eq. 58) behind the same interface as JSBSim. No I/O.

The body is integrated by the project's one copy of eq. 58,
:func:`rdv.math.dynamics.pointmass_aircraft_step`, with state (x, y, z, v, γ, ψ) and input
U = (F_T, F_N, η). This backend fixes the frame so that the paper's equations read in
aviation conventions: **x north, y east, z up** (metres from a geodetic origin at the
start point, height 0), ψ the true heading (clockwise from north) and η the bank angle,
positive right wing down. With x north and y east, ẋ = v cos γ cos ψ and ẏ = v cos γ sin ψ,
and ψ̇ = F_N sin η /(m v cos γ) > 0 for a right bank, as a pilot expects.

What eq. 58 leaves open is modelled simply (and named here, not hidden):

* **Forces.** F_T = T − D along the velocity, F_N the lift (α is small, so T sin α is
  dropped). Thrust T = η_p·P·σ·throttle / V, capped at a static thrust; drag
  D = q S (C_D0 + k C_L²); air density from the ISA troposphere. Defaults approximate a
  Cessna 172 (the c172x JSBSim model), so the same setpoints give roughly the same
  flight on both backends.
* **Inner loops** (:func:`pointmass_autopilot_step`): the bank η follows the bank target
  at ≤ 25°/s (first order, 0.5 s); F_N makes γ approach its target with a 1 s time
  constant within a load-factor limit; the autothrottle inverts the force model for a
  first-order airspeed response. A pitch target becomes a γ target through the α needed
  for lift. Bank, airspeed and pitch limits are those of :mod:`rdv.uav_bridge.inner_loops`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rdv.math.dynamics import (
    AC_GAMMA,
    AC_PSI,
    AC_V,
    AC_X,
    AC_Y,
    AC_Z,
    U_ETA,
    U_FN,
    U_FT,
    PointMassAircraftParams,
    pointmass_aircraft_step,
)
from rdv.math.geodesy import GeodeticPoint, ned_to_geodetic
from rdv.uav_bridge.inner_loops import (
    G_MPS2,
    J3CUB_ENVELOPE,
    Envelope,
    apply_envelope,
    clamp,
    wrap_pi,
)
from rdv.uav_bridge.state import AircraftState, FlightTarget, InitialCondition

__all__ = ["DT_S", "PRESETS", "PointMassAero", "PointMassBackend", "PointMassGains",
           "PointMassLoopState", "isa_density_kgpm3", "pointmass_autopilot_step"]

DT_S = 1.0 / 50.0
RHO0_KGPM3 = 1.225


def isa_density_kgpm3(alt_m: float) -> float:
    """ISA troposphere density at geometric ≈ geopotential altitude (valid to 11 km)."""
    return RHO0_KGPM3 * (1.0 - 2.25577e-5 * clamp(alt_m, -500.0, 11000.0)) ** 4.2559


@dataclass(frozen=True, slots=True)
class PointMassAero:
    """Mass, lift and drag of the point mass (defaults: Cessna 172 at 2480 lb)."""

    mass_kg: float = 1125.0
    wing_area_m2: float = 16.17
    cd0: float = 0.036
    k_induced: float = 0.058
    cl0: float = 0.31
    cl_alpha_per_rad: float = 4.6
    power_w: float = 83000.0          # propeller efficiency × rated power at sea level
    static_thrust_n: float = 2400.0
    load_factor_max: float = 2.5

    def thrust_n(self, throttle: float, v_mps: float, rho: float) -> float:
        avail = self.power_w * (rho / RHO0_KGPM3) / max(v_mps, 1.0)
        return throttle * min(avail, self.static_thrust_n)

    def drag_n(self, v_mps: float, rho: float, lift_n: float) -> float:
        qs = 0.5 * rho * v_mps * v_mps * self.wing_area_m2
        cl = lift_n / qs if qs > 1e-6 else 0.0
        return qs * (self.cd0 + self.k_induced * cl * cl)

    def alpha_rad(self, v_mps: float, rho: float, lift_n: float) -> float:
        qs = 0.5 * rho * v_mps * v_mps * self.wing_area_m2
        cl = lift_n / qs if qs > 1e-6 else 0.0
        return (cl - self.cl0) / self.cl_alpha_per_rad


# A Piper J3 Cub (JSBSim's J3Cub): 967 lb, 178.5 ft², aspect ratio 7 (e ≈ 0.75), lift
# from its USA-35B table near α = 0, a 65 hp Continental at ≈ 0.7 propeller efficiency.
J3CUB_AERO = PointMassAero(mass_kg=439.0, wing_area_m2=16.58, cd0=0.040, k_induced=0.061,
                           cl0=0.53, cl_alpha_per_rad=5.5, power_w=34000.0,
                           static_thrust_n=1100.0, load_factor_max=2.5)
# The aircraft the point mass models (rdv uav-bridge --backend pointmass --aircraft NAME).
PRESETS: dict[str, tuple[PointMassAero, Envelope]] = {
    "c172x": (PointMassAero(), Envelope()),
    "c172p": (PointMassAero(), Envelope()),
    "J3Cub": (J3CUB_AERO, J3CUB_ENVELOPE),
}


@dataclass(frozen=True, slots=True)
class PointMassGains:
    roll_k_per_s: float = 2.0
    roll_rate_max_rps: float = math.radians(25.0)
    gamma_tau_s: float = 1.0
    gamma_rate_max_rps: float = math.radians(6.0)
    speed_tau_s: float = 4.0
    accel_max_mps2: float = 1.5


class PointMassLoopState(NamedTuple):
    bank_rad: float = 0.0       # the applied η (the bank has dynamics)
    lift_n: float = 0.0         # the last F_N (for α and drag)


def pointmass_autopilot_step(gains: PointMassGains, aero: PointMassAero, env: Envelope,
                             st: PointMassLoopState, s: AircraftState, target: FlightTarget,
                             dt_s: float) -> tuple[PointMassLoopState, tuple[float, float, float],
                                                   float]:
    """Inner loops of the point mass: returns (state', U = (F_T, F_N, η), throttle)."""
    t = apply_envelope(env, target, s)
    m, g = aero.mass_kg, G_MPS2
    v = max(s.airspeed_mps, 1.0)
    rho = s.air_density_kgpm3
    gamma = s.flight_path_rad
    # Bank: rate-limited first order.
    rate = clamp(gains.roll_k_per_s * (t.roll_rad - st.bank_rad), -gains.roll_rate_max_rps,
                 gains.roll_rate_max_rps)
    eta = st.bank_rad + rate * dt_s
    ceta = max(math.cos(eta), 0.2)
    # Normal force: γ target directly, or from the pitch target through α.
    if t.gamma_rad is not None:
        gamma_cmd = t.gamma_rad
    else:
        assert t.pitch_rad is not None
        lift_level = m * g * math.cos(gamma) / ceta
        gamma_cmd = t.pitch_rad - aero.alpha_rad(v, rho, lift_level) * ceta
    gdot = clamp((gamma_cmd - gamma) / gains.gamma_tau_s, -gains.gamma_rate_max_rps,
                 gains.gamma_rate_max_rps)
    fn = m * (v * gdot + g * math.cos(gamma)) / ceta
    fn = clamp(fn, 0.0, aero.load_factor_max * m * g)
    # Tangential force: autothrottle (inverse of the force model) or open-loop throttle.
    drag = aero.drag_n(v, rho, fn)
    avail = aero.thrust_n(1.0, v, rho)
    if t.airspeed_mps is not None:
        accel = clamp((t.airspeed_mps - v) / gains.speed_tau_s, -gains.accel_max_mps2,
                      gains.accel_max_mps2)
        throttle = clamp((m * (accel + g * math.sin(gamma)) + drag) / avail, 0.0, 1.0)
    else:
        assert t.throttle is not None
        throttle = t.throttle
    ft = throttle * avail - drag
    return PointMassLoopState(eta, fn), (ft, fn, eta), throttle


class PointMassBackend:
    """Eq. 58 point mass with the inner loops above; same interface as JSBSimBackend."""

    dt_s: float = DT_S

    def __init__(self, ic: InitialCondition, *, aero: PointMassAero | None = None,
                 gains: PointMassGains | None = None, envelope: Envelope | None = None) -> None:
        self.aero = aero or PointMassAero()
        self.gains = gains or PointMassGains()
        self.envelope = envelope or Envelope()
        self.origin = GeodeticPoint(ic.lat_rad, ic.lon_rad, 0.0)
        self._params = PointMassAircraftParams(mass_kg=self.aero.mass_kg, g_mps2=G_MPS2)
        self._x = np.array([[0.0, 0.0, ic.alt_m, ic.airspeed_mps, 0.0,
                             wrap_pi(ic.heading_rad)]])
        lift = self.aero.mass_kg * G_MPS2
        self._loop = PointMassLoopState(0.0, lift)
        rho = isa_density_kgpm3(ic.alt_m)
        drag = self.aero.drag_n(ic.airspeed_mps, rho, lift)
        self._throttle = clamp(drag / self.aero.thrust_n(1.0, ic.airspeed_mps, rho), 0.0, 1.0)
        self._steps = 0
        self._rates = (0.0, 0.0, 0.0)
        self.state = self._make_state()

    @property
    def engine_running(self) -> bool:
        return True

    def _make_state(self) -> AircraftState:
        x = self._x[0]
        north, east, up = float(x[AC_X]), float(x[AC_Y]), float(x[AC_Z])
        v, gam, psi = float(x[AC_V]), float(x[AC_GAMMA]), float(x[AC_PSI])
        lat, lon, alt = ned_to_geodetic(north, east, -up, self.origin)
        rho = isa_density_kgpm3(up)
        eta, lift = self._loop.bank_rad, self._loop.lift_n
        alpha = self.aero.alpha_rad(v, rho, lift)
        cg = math.cos(gam)
        p, gdot, psidot = self._rates
        pitch = gam + alpha * math.cos(eta)
        return AircraftState(
            time_s=self._steps * DT_S, lat_rad=lat, lon_rad=lon, alt_m=alt,
            v_north_mps=v * cg * math.cos(psi), v_east_mps=v * cg * math.sin(psi),
            v_down_mps=-v * math.sin(gam),
            roll_rad=eta, pitch_rad=pitch, yaw_rad=psi,
            roll_rate_rps=p,
            pitch_rate_rps=gdot * math.cos(eta) + psidot * math.sin(eta) * math.cos(pitch),
            yaw_rate_rps=psidot * math.cos(eta) * math.cos(pitch) - gdot * math.sin(eta),
            airspeed_mps=v, eas_mps=v * math.sqrt(rho / RHO0_KGPM3),
            alpha_rad=alpha, beta_rad=0.0, throttle=self._throttle, air_density_kgpm3=rho)

    def step(self, target: FlightTarget) -> AircraftState:
        prev_eta = self._loop.bank_rad
        self._loop, (ft, fn, eta), self._throttle = pointmass_autopilot_step(
            self.gains, self.aero, self.envelope, self._loop, self.state, target, DT_S)
        u = np.empty((1, 3))
        u[0, U_FT], u[0, U_FN], u[0, U_ETA] = ft, fn, eta
        before = self._x[0].copy()
        self._x = pointmass_aircraft_step(self._x, u, DT_S, self._params)
        after = self._x[0]
        self._rates = ((eta - prev_eta) / DT_S,
                       (after[AC_GAMMA] - before[AC_GAMMA]) / DT_S,
                       wrap_pi(after[AC_PSI] - before[AC_PSI]) / DT_S)
        self._steps += 1
        self.state = self._make_state()
        return self.state

    def close(self) -> None:
        pass
