"""Per-kind controller registry for the agent process: guidance + own odometry → command.

Each body kind has one :class:`ControllerSpec`:

* ``make_params(mapping)`` builds the kind's (frozen) control parameters from the
  scenario's ``control`` table (ConfigError naming the key on bad input);
* ``command(uc, odom, params, state)`` returns ``(u, state)``: the command vector for
  the body (layout documented by the world's body registry, :mod:`rdv.world.bodies`) and the
  controller's next internal state (None for stateless controllers);
* ``command_size(M)`` is the length of ``u`` in M dimensions;
* ``guidance_point(positions, velocities, params)``, optional: the points (K, M) the
  guidance of eq. 4 runs on, from positions and velocities (K, M) of the agent and of
  its neighbours' beacons (default: the positions themselves). The fixed-wing kind
  runs it on orbit centres, since an aircraft cannot stop at the rendezvous point.

``single_integrator`` is defined here: its command is the guidance velocity Uc
itself (eq. 4 read as Ẋ = Uc). The other kinds (double_integrator, car,
pointmass_aircraft) are added as one entry each calling the pure functions of
:mod:`rdv.math.control`; nothing else in the agent process changes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError

__all__ = ["CONTROLLERS", "ControllerSpec", "OdomView", "no_params",
           "single_integrator_command"]


@dataclass(frozen=True)
class OdomView:
    """The agent's own sensor reading, as arrays.

    position (M,) m, velocity (M,) m/s, heading rad (None when the kind has none),
    aux (A,) kind-specific extras, t sim seconds.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    heading: float | None
    aux: np.ndarray


ControlFn = Callable[[np.ndarray, OdomView, Any, Any], tuple[np.ndarray, Any]]


@dataclass(frozen=True)
class ControllerSpec:
    kind: str
    command: ControlFn
    make_params: Callable[[Mapping[str, Any]], Any]
    command_size: Callable[[int], int]
    doc: str = ""
    guidance_point: Callable[[np.ndarray, np.ndarray, Any], np.ndarray] | None = None


def no_params(mapping: Mapping[str, Any]) -> None:
    """For kinds without control parameters: the table must be empty."""
    if mapping:
        key = next(iter(mapping))
        raise ConfigError(f"control.{key}", "this kind takes no control parameters")
    return None


def single_integrator_command(uc: np.ndarray, odom: OdomView, params: Any, state: Any
                              ) -> tuple[np.ndarray, Any]:
    """Single integrator Ẋ = U: the command is the guidance velocity, U = Uc (M,) m/s."""
    return np.asarray(uc, dtype=np.float64).copy(), None


CONTROLLERS: dict[str, ControllerSpec] = {
    "single_integrator": ControllerSpec(
        kind="single_integrator", command=single_integrator_command, make_params=no_params,
        command_size=lambda m: m, doc="u = Uc, the velocity (M,) m/s"),
}

# The dynamical kinds (double_integrator, car, pointmass_aircraft): one entry each, around
# the pure controllers of rdv/math/control.py (see rdv/agent/control_kinds.py).
from rdv.agent.control_kinds import controller_specs  # noqa: E402

CONTROLLERS.update(controller_specs())
