"""Body dynamics, as pure step functions over numpy arrays (no I/O).

Every function maps (state, input, dt) to the next state. The whole-swarm simulator and
the world process integrate bodies with these same functions.

Single integrator (eq. 4 read as Ẋ = Uc): positions X (N, M) metres, input U (N, M) m/s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["INTEGRATORS", "euler_step", "rk4_step", "single_integrator_step"]

VectorField = Callable[[np.ndarray], np.ndarray]


def single_integrator_step(positions_m: np.ndarray, velocity_mps: np.ndarray, dt_s: float
                           ) -> np.ndarray:
    """X(t + dt) = X(t) + dt · U for Ẋ = U held constant over the step (zero-order hold)."""
    return positions_m + dt_s * velocity_mps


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
