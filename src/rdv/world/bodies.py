"""Per-kind body registry for the world process: state layout, initialisation, step,
odometry and failsafe, each over all bodies of one kind at once (rows).

One :class:`BodySpec` per kind:

* ``make_params(mapping)``: the kind's frozen parameters from the scenario's
  ``[world.bodies.<kind>]`` table (ConfigError naming the key on bad input);
* ``state_size(M)`` / ``command_size(M)``: widths S and C of a state row and a command
  row in M dimensions (the command layout is what the agent's controller sends);
* ``init(pose, M, params)``: the state row (S,) of a body appearing at ``pose``;
* ``step(states (n, S), commands (n, C), dt_s, params)`` → next states (n, S): a pure
  step function from :mod:`rdv.math.dynamics` (never mutating its arguments);
* ``odometry(states, params)`` → :class:`OdomRows` (what the agent's sensor reports);
* ``failsafe(states, params)`` → commands (n, C) for a body whose agent went silent.

Only ``single_integrator`` is registered here. double_integrator, car and
pointmass_aircraft are one entry each around the step functions of rdv/math/dynamics.py.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.math.dynamics import single_integrator_step

__all__ = ["BODIES", "BodySpec", "InitialPose", "OdomRows", "single_integrator_spec"]


@dataclass(frozen=True)
class InitialPose:
    """Where a body appears: position (M,) m, heading rad (None: the kind's default),
    velocity (M,) m/s (None: at rest)."""

    position: tuple[float, ...]
    heading: float | None = None
    velocity: tuple[float, ...] | None = None


@dataclass(frozen=True)
class OdomRows:
    """Odometry of n bodies: positions (n, M), velocities (n, M), headings (n,) or None
    for kinds without one, aux (n, A) kind-specific extras (A may be 0)."""

    positions: np.ndarray
    velocities: np.ndarray
    headings: np.ndarray | None
    aux: np.ndarray


@dataclass(frozen=True)
class BodySpec:
    kind: str
    make_params: Callable[[Mapping[str, Any]], Any]
    state_size: Callable[[int], int]
    command_size: Callable[[int], int]
    init: Callable[[InitialPose, int, Any], np.ndarray]
    step: Callable[[np.ndarray, np.ndarray, float, Any], np.ndarray]
    odometry: Callable[[np.ndarray, Any], OdomRows]
    failsafe: Callable[[np.ndarray, Any], np.ndarray]
    doc: str = ""


def _no_params(mapping: Mapping[str, Any]) -> None:
    if mapping:
        raise ConfigError(f"{next(iter(mapping))}", "this body kind takes no parameters")
    return None


# --------------------------------------------------------------------------- single integrator
# State row: [X (M) m, U (M) m/s], U being the velocity applied over the last step (it is
# the body's velocity, which odometry reports).


def _si_init(pose: InitialPose, m: int, params: Any) -> np.ndarray:
    x = np.asarray(pose.position, dtype=np.float64)
    v = np.zeros(m) if pose.velocity is None else np.asarray(pose.velocity, dtype=np.float64)
    return np.concatenate([x, v])


def _si_step(states: np.ndarray, commands: np.ndarray, dt_s: float, params: Any) -> np.ndarray:
    m = commands.shape[1]
    x = single_integrator_step(states[:, :m], commands, dt_s)
    return np.concatenate([x, commands], axis=1)


def _si_odometry(states: np.ndarray, params: Any) -> OdomRows:
    m = states.shape[1] // 2
    return OdomRows(positions=states[:, :m], velocities=states[:, m:], headings=None,
                    aux=np.zeros((states.shape[0], 0)))


def _si_failsafe(states: np.ndarray, params: Any) -> np.ndarray:
    return np.zeros((states.shape[0], states.shape[1] // 2))


single_integrator_spec = BodySpec(
    kind="single_integrator", make_params=_no_params, state_size=lambda m: 2 * m,
    command_size=lambda m: m, init=_si_init, step=_si_step, odometry=_si_odometry,
    failsafe=_si_failsafe,
    doc="Ẋ = U; command U (M,) m/s; state [X, U]; failsafe U = 0")

BODIES: dict[str, BodySpec] = {"single_integrator": single_integrator_spec}

# The dynamical kinds (double_integrator, car, pointmass_aircraft): one entry each, around
# the pure step functions of rdv/math/dynamics.py (see rdv/world/body_kinds.py).
from rdv.world.body_kinds import body_specs  # noqa: E402

BODIES.update(body_specs())
