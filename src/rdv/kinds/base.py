"""What a kind is: the record every kind module fills in, its state and command layouts,
what a body's sensor reports, and the parsing of its parameter tables.

A :class:`Kind` joins one controller (every kind has one) with one :class:`Body` (the
kinds this software integrates: the world process and the whole-swarm simulator step
it; None for a kind whose body is a MAVLink vehicle). Every function works on rows, one
per agent of the kind, so the world steps all bodies of a kind at once, the simulator
all agents of the swarm, and an agent process its one row.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from rdv.comms.config import ConfigError, field_float

__all__ = ["Body", "InitialPose", "Kind", "Layout", "OdomRows", "OdomView", "axes",
           "checked", "gains3", "number", "table"]

T = TypeVar("T")


# --------------------------------------------------------------------------- layouts


@dataclass(frozen=True)
class Layout:
    """The named columns of a state or command row: ``layout["theta"]`` is a slice,
    ``columns`` one label per column with its unit (what the simulator records)."""

    fields: tuple[tuple[str, slice], ...]
    columns: tuple[str, ...]

    @classmethod
    def of(cls, *parts: tuple[str, tuple[str, ...]]) -> Layout:
        """Consecutive parts, each (name, its column labels)."""
        fields, columns = [], []
        for name, labels in parts:
            fields.append((name, slice(len(columns), len(columns) + len(labels))))
            columns.extend(labels)
        return cls(tuple(fields), tuple(columns))

    def __getitem__(self, name: str) -> slice:
        return dict(self.fields)[name]

    @property
    def size(self) -> int:
        return len(self.columns)


def axes(prefix: str, m: int) -> tuple[str, ...]:
    """Column labels of an M-vector: ``prefix_x``, ``prefix_y``, ``prefix_z``."""
    names = "xyz" if m <= 3 else [str(k) for k in range(m)]
    return tuple(f"{prefix}_{a}" for a in names[:m])


# --------------------------------------------------------------------------- poses and sensors


@dataclass(frozen=True)
class InitialPose:
    """Where a body appears: position (M,) m, heading rad (None: the kind's default),
    velocity (M,) m/s (None: at rest)."""

    position: tuple[float, ...]
    heading: float | None = None
    velocity: tuple[float, ...] | None = None


@dataclass(frozen=True)
class OdomRows:
    """Odometry of n bodies: positions (n, M) m, velocities (n, M) m/s, headings (n,) rad
    or None for kinds without one, aux (n, A) kind-specific extras (A may be 0)."""

    positions: np.ndarray
    velocities: np.ndarray
    headings: np.ndarray | None
    aux: np.ndarray

    @classmethod
    def of(cls, view: OdomView) -> OdomRows:
        """One agent's reading as one row."""
        return cls(positions=np.asarray(view.position, dtype=np.float64)[None, :],
                   velocities=np.asarray(view.velocity, dtype=np.float64)[None, :],
                   headings=None if view.heading is None else np.array([view.heading]),
                   aux=np.asarray(view.aux, dtype=np.float64).reshape(1, -1))


@dataclass(frozen=True)
class OdomView:
    """The agent's own sensor reading, as arrays: t sim seconds, position (M,) m,
    velocity (M,) m/s, heading rad (None when the kind has none), aux (A,) extras."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    heading: float | None
    aux: np.ndarray


# --------------------------------------------------------------------------- the record

Rows = np.ndarray
Control = Callable[[Rows, OdomRows, Any, Any, float], tuple[Rows, Any]]


@dataclass(frozen=True)
class Body:
    """A body the world and the simulator integrate, rows = bodies of the kind.

    params(mapping)                  the kind's ``[world.bodies.<kind>]`` table → frozen params
    state_layout(M)                  the state row's named columns
    init(pose, M, params)            the state row (S,) of a body appearing at ``pose``
    step(states, commands, dt_s, params)   next states (n, S), never mutating its inputs
    odometry(states, params)         :class:`OdomRows`: what the agent's sensor reports
    failsafe(states, params)         commands (n, C) for a body whose agent went silent
    start(positions, rest, heading_rad, params)   the simulator's start rows from
                                     positions (N, M) and the rest of the state as
                                     ``rdv.sim.core.run(initial_state=...)`` gives it
                                     (None: at rest, at ``heading_rad``)
    actuated(commands, params)       what the actuators deliver of the commands (the
                                     simulator's control effort)
    lead(row, position, velocity, params)   the state row of a leader driven along a path
                                     (None: this kind cannot be driven)
    govern(states, commands, dt_s, params, max_speed_mps)   what the body does of commands
                                     it did not compute itself: the commands (n, C)
                                     within the kind's actuator limits and keeping its
                                     speed ≤ max_speed_mps (m/s) over a step of dt_s, and
                                     (n,) bool, the rows the speed bound cut. The world
                                     applies it to every agent's command; rows within
                                     every limit come back bit for bit.
    """

    params: Callable[[Mapping[str, Any]], Any]
    state_layout: Callable[[int], Layout]
    init: Callable[[InitialPose, int, Any], np.ndarray]
    step: Callable[[Rows, Rows, float, Any], Rows]
    odometry: Callable[[Rows, Any], OdomRows]
    failsafe: Callable[[Rows, Any], Rows]
    start: Callable[[Rows, np.ndarray | None, float, Any], Rows]
    actuated: Callable[[Rows, Any], Rows] = lambda commands, params: commands
    lead: Callable[[np.ndarray, np.ndarray, np.ndarray, Any], np.ndarray] | None = None
    govern: Callable[[Rows, Rows, float, Any, float], tuple[Rows, np.ndarray]] | None = None


@dataclass(frozen=True)
class Kind:
    """Everything the software knows about one kind of agent.

    control_params(mapping)   the kind's ``control`` table → frozen control params
    control(uc, odom, params, state, dt_s)   commands (n, C) for rows of agents from their
                              guidance Uc (n, M) and their own odometry (:class:`OdomRows`;
                              never a neighbour's), and the controller's next state (None
                              to start); dt_s is the time since the previous call (0 on
                              the first)
    command_layout(M)         the command row's named columns (what the body takes)
    guidance_point(positions, velocities, params)   the points (K, M) the guidance of
                              eq. 4 runs on (None: the positions themselves)
    body                      the :class:`Body`, or None when the body is a MAVLink vehicle
    dims                      the dimensions M the kind lives in
    sim_params(config)        (body params, control params) from the simulator's flat
                              parameters (``rdv.sim.core.SimConfig``: b, Kd, K1, K2,
                              saturation, drift, car, aircraft, aircraft_gains,
                              airspeed_mps); None for a kind the simulator cannot run
    sim_knobs                 which of the simulator's per-kind parameters it reads
    describe(control params)  what the simulator's summary reports of the controller
    check_period(control params, T)   ConfigError when the sampled controller cannot work
                              at control period T (None: any T)
    control_apart(uc, odom, params, state, dt_s, clearances)   the controller of an agent
                              that keeps a separation: as ``control``, and each row also
                              keeps its barrier (a :class:`rdv.math.separation.Clearance`
                              per row) in the body's own motion where that is not the
                              guidance: a car's speed along its heading, a double
                              integrator's braking (None: ``control``, whose input is the
                              projected guidance, which a single integrator moves at)
    """

    name: str
    doc: str
    control_params: Callable[[Mapping[str, Any]], Any]
    control: Control
    command_layout: Callable[[int], Layout]
    body: Body | None = None
    guidance_point: Callable[[np.ndarray, np.ndarray, Any], np.ndarray] | None = None
    dims: tuple[int, ...] = (1, 2, 3)
    sim_params: Callable[[Any], tuple[Any, Any]] | None = None
    sim_knobs: tuple[str, ...] = ()
    describe: Callable[[Any], dict[str, Any]] = lambda params: {}
    check_period: Callable[[Any, float], None] | None = None
    control_apart: Callable[[Rows, OdomRows, Any, Any, float, list[Any]], tuple[Rows, Any]] \
        | None = None

    def steer(self, uc: Rows, odom: OdomRows, params: Any, state: Any, dt_s: float,
              clearances: list[Any] | None = None) -> tuple[Rows, Any]:
        """``control``, or ``control_apart`` when the rows keep a separation."""
        if clearances is not None and self.control_apart is not None:
            return self.control_apart(uc, odom, params, state, dt_s, clearances)
        return self.control(uc, odom, params, state, dt_s)

    def command_size(self, m: int) -> int:
        return self.command_layout(m).size

    def command(self, uc: np.ndarray, view: OdomView, params: Any, state: Any,
                clearance: Any = None) -> tuple[np.ndarray, Any]:
        """One agent's command (C,) from its guidance Uc (M,) and its own reading; the
        state is (sim time of this call, the controller's state). With a ``clearance``
        (:class:`rdv.math.separation.Clearance`) the command also keeps the barrier."""
        t_prev, inner = (None, None) if state is None else state
        dt_s = 0.0 if t_prev is None else max(0.0, view.t - t_prev)
        u, inner = self.steer(np.asarray(uc, dtype=np.float64)[None, :], OdomRows.of(view),
                              params, inner, dt_s, None if clearance is None else [clearance])
        return u[0], (view.t, inner)

    @property
    def flies_a_vehicle(self) -> bool:
        """True for a kind whose body is a MAVLink vehicle, not the world's."""
        return self.body is None


# --------------------------------------------------------------------------- parameter tables


def table(mapping: Mapping[str, Any], defaults: Mapping[str, Any], where: str = ""
          ) -> dict[str, Any]:
    """``mapping`` over ``defaults``; a key without a default is a ConfigError naming it
    (``where`` is the table's prefix, e.g. ``"control."``)."""
    out = dict(defaults)
    for key, value in mapping.items():
        if key not in defaults:
            takes = ", ".join(sorted(defaults)) or "nothing"
            raise ConfigError(f"{where}{key}", f"unknown key; this kind takes {takes}")
        out[key] = value
    return out


def number(value: Any, key: str, where: str = "", **bounds: Any) -> float:
    """``value`` as a finite float within ``bounds`` (see field_float), named ``where`` + key."""
    return field_float(value, f"{where}{key}", **bounds)


def gains3(value: Any, key: str, where: str = "") -> float | tuple[float, float, float]:
    """One positive gain, or three."""
    if isinstance(value, list | tuple):
        if len(value) != 3:
            raise ConfigError(f"{where}{key}", f"must be one number or three, got {value!r}")
        return tuple(number(v, key, where, min_value=0.0, min_exclusive=True) for v in value)
    return number(value, key, where, min_value=0.0, min_exclusive=True)


def checked(make: Callable[[], T], field: str) -> T:
    """``make()``, with the ValueError of a params dataclass as a ConfigError on ``field``."""
    try:
        return make()
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(field, str(err)) from None


