"""The car-like UGV: a kinematic bicycle (eqs. 47-48, erratum 3) and its controllers:
section IV's law (eqs. 49-50) and a gathering law for a real steering stop.

* State row [x, y, θ, v] (m, m, rad, m/s), and [z] after them when M = 3: a car on the
  plane z = const, so cars can share a 3-D world with aircraft. The position is the rear
  axle's midpoint (the bicycle's reference point): a car's body disc, when the scenario
  gives it a size, is centred there.
* Command (ω_h rad/s, φ rad): rear-wheel speed and steering, from the agent's own pose.
  Control table: ``law`` ``"paper"`` (the default: Q⁻¹(K1·|Uc|, K2·wrap(arg Uc − θ)),
  eqs. 49-50 as printed, with ``K1``, ``K2``) or ``"gather"`` (eq. 50 on the nose or
  the tail, whichever faces X + τ·Uc, slowing with the heading error, a turning
  manoeuvre when that point is inside a turning circle, and a stop near it:
  :func:`rdv.math.control.car_gather_command`, with ``K1``, ``K2``, ``lookahead_s``,
  ``stop_m``, ``hysteresis``); and the agent's model of its car:
  ``wheel_radius_m``,
  ``wheelbase_m``, ``max_steer_rad``. With a separation to keep, either law's speed is
  then limited to what the barrier allows along the car's heading
  (:func:`rdv.math.separation.safe_speeds`).
* Body parameters (``[world.bodies.car]``): ``wheel_radius_m``, ``wheelbase_m``,
  ``max_steer_rad``, ``max_wheel_speed_radps``. Odometry: position, velocity
  v·(cos θ, sin θ[, 0]), heading θ. Failsafe: stop (ω_h = 0, φ = 0). The world's
  speed bound limits |ω_h| to v_max / r (with the steering stop and the wheel limit).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.kinds.base import Body, InitialPose, Kind, Layout, OdomRows, checked, number, table
from rdv.math.control import (
    CarGains,
    CarGatherGains,
    car_control,
    car_gather_command,
    car_wheel_command,
)
from rdv.math.dynamics import (
    POSE_THETA,
    POSE_X,
    POSE_Y,
    CarParams,
    car_rates,
    car_step,
    saturate,
)
from rdv.math.separation import Clearance, safe_speeds

__all__ = ["CONTROL_LAWS", "KIND", "CarControl"]

# The car's controllers: section IV's law as printed, and the gathering law.
CONTROL_LAWS = ("paper", "gather")

_PARTS = (("xy", ("x_m", "y_m")), ("theta", ("theta_rad",)), ("v", ("v_mps",)))
_PLANE, _SPACE = Layout.of(*_PARTS), Layout.of(*_PARTS, ("z", ("z_m",)))
_POSE = slice(POSE_X, POSE_THETA + 1)          # (x, y, θ), as rdv.math.dynamics.car_step
_V, _Z = _PLANE["v"].start, _SPACE["z"].start
_COMMAND = Layout.of(("wheel_speed", ("wheel_speed_radps",)), ("steer", ("steer_rad",)))


@dataclass(frozen=True)
class CarControl:
    """The car's controller: ``gains`` of eq. 50 (law "paper") or of the gathering law
    (``gather`` set: law "gather"), and the agent's ``model`` of its car."""

    gains: CarGains
    model: CarParams
    gather: CarGatherGains | None = None

    @property
    def law(self) -> str:
        return "paper" if self.gather is None else "gather"


def state_layout(m: int) -> Layout:
    _check_dim(m)
    return _PLANE if m == 2 else _SPACE


def command_layout(m: int) -> Layout:
    return _COMMAND


def _check_dim(m: int) -> None:
    if m not in (2, 3):
        raise ConfigError("dim", f"cars drive in the plane: the world needs M = 2 or 3, "
                          f"got {m}")


def _model_table(mapping: Mapping[str, Any], extra: Mapping[str, Any], where: str
                 ) -> dict[str, Any]:
    d = CarParams()
    return table(mapping, {**extra, "wheel_radius_m": d.wheel_radius_m,
                           "wheelbase_m": d.wheelbase_m, "max_steer_rad": d.max_steer_rad},
                 where)


def body_params(mapping: Mapping[str, Any]) -> CarParams:
    p = _model_table(mapping, {"max_wheel_speed_radps": None}, "")
    vals = {k: (None if v is None else number(v, k)) for k, v in p.items()}
    return checked(lambda: CarParams(**vals), "params")


def init(pose: InitialPose, m: int, params: CarParams) -> np.ndarray:
    _check_dim(m)
    p = np.asarray(pose.position, dtype=np.float64)
    row = [p[0], p[1], 0.0 if pose.heading is None else float(pose.heading), 0.0]
    if m == 3:
        row.append(p[2])
    return np.asarray(row)


def step(states: np.ndarray, commands: np.ndarray, dt_s: float, params: CarParams
         ) -> np.ndarray:
    out = states.copy()
    out[:, _POSE] = car_step(states[:, _POSE], commands[:, 0], commands[:, 1], dt_s, params)
    out[:, _V] = car_rates(commands[:, 0], commands[:, 1], params)[0]
    return out


def odometry(states: np.ndarray, params: CarParams) -> OdomRows:
    three = states.shape[1] > _Z
    theta, v = states[:, POSE_THETA], states[:, _V]
    cols = [states[:, POSE_X], states[:, POSE_Y]] + ([states[:, _Z]] if three else [])
    vel = [v * np.cos(theta), v * np.sin(theta)] + ([np.zeros_like(v)] if three else [])
    return OdomRows(positions=np.stack(cols, axis=1), velocities=np.stack(vel, axis=1),
                    headings=theta.copy(), aux=np.zeros((states.shape[0], 0)))


def failsafe(states: np.ndarray, params: CarParams) -> np.ndarray:
    return np.zeros((states.shape[0], 2))


def start(positions: np.ndarray, rest: np.ndarray | None, heading_rad: float,
          params: CarParams) -> np.ndarray:
    """[x, y, θ, v = 0(, z)]: ``rest`` is the start headings θ (N,) (None: heading_rad)."""
    n, m = positions.shape
    _check_dim(m)
    out = np.zeros((n, 4 if m == 2 else 5))
    out[:, _PLANE["xy"]] = positions[:, :2]
    out[:, POSE_THETA] = heading_rad if rest is None else rest
    if m == 3:
        out[:, _Z] = positions[:, 2]
    return out


def govern(states: np.ndarray, commands: np.ndarray, dt_s: float, params: CarParams,
           max_speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """(ω_h, φ) within the car's stops (|φ| ≤ φ_max, |ω_h| ≤ its wheel limit), and
    |ω_h| ≤ max_speed_mps / r, so that |v| = r·|ω_h| ≤ max_speed_mps."""
    wheel = commands[:, 0]
    if params.max_wheel_speed_radps is not None:
        wheel = saturate(wheel, params.max_wheel_speed_radps)
    limit = max_speed_mps / params.wheel_radius_m
    over = np.abs(wheel) > limit
    out = np.stack([np.clip(wheel, -limit, limit),
                    saturate(commands[:, 1], params.max_steer_rad)], axis=1)
    return out, over


def lead(row: np.ndarray, position: np.ndarray, velocity: np.ndarray, params: CarParams
         ) -> np.ndarray:
    """On the path at ``position``, heading along ``velocity`` (kept while it is 0)."""
    out = row.copy()
    out[_PLANE["xy"]] = position[:2]
    speed = math.hypot(velocity[0], velocity[1])
    if speed > 0.0:
        out[POSE_THETA] = math.atan2(velocity[1], velocity[0])
    out[_V] = speed
    return out


_GATHER = CarGatherGains()


def control_params(mapping: Mapping[str, Any]) -> CarControl:
    law = mapping.get("law", "paper")
    if law not in CONTROL_LAWS:
        raise ConfigError("control.law", f"must be one of {', '.join(CONTROL_LAWS)}, "
                          f"got {law!r}")
    gather_keys = {"lookahead_s": _GATHER.lookahead_s, "stop_m": _GATHER.stop_m,
                   "hysteresis": _GATHER.hysteresis}
    p = _model_table({k: v for k, v in mapping.items() if k != "law"},
                     {"K1": 0.5, "K2": 4.0, **(gather_keys if law == "gather" else {})},
                     "control.")
    vals = {k: None if v is None else number(v, k, "control.") for k, v in p.items()}
    model = checked(lambda: CarParams(wheel_radius_m=vals["wheel_radius_m"],
                                      wheelbase_m=vals["wheelbase_m"],
                                      max_steer_rad=vals["max_steer_rad"]), "control")
    gather = None
    if law == "gather":
        gather = checked(lambda: CarGatherGains(
            K1=vals["K1"], K2=vals["K2"], lookahead_s=vals["lookahead_s"],
            stop_m=vals["stop_m"], hysteresis=vals["hysteresis"]), "control")
    return checked(lambda: CarControl(CarGains(K1=vals["K1"], K2=vals["K2"]), model, gather),
                   "control")


def _poses(odom: OdomRows) -> np.ndarray:
    if odom.headings is None:
        raise ValueError("car odometry carries no heading")
    return np.column_stack([odom.positions[:, 0], odom.positions[:, 1], odom.headings])


def control(uc: np.ndarray, odom: OdomRows, params: CarControl, state: Any, dt_s: float
            ) -> tuple[np.ndarray, Any]:
    pose = _poses(odom)
    if params.gather is not None:
        v, steer, state = car_gather_command(pose, uc[:, :2], params.gather, params.model,
                                             state)
        wheel, steer = car_wheel_command(v, steer, params.model)
        return np.stack([wheel, steer], axis=1), state
    wheel, steer = car_control(pose, uc[:, :2], params.gains, params.model)
    return np.stack([wheel, steer], axis=1), None


def control_apart(uc: np.ndarray, odom: OdomRows, params: CarControl, state: Any,
                  dt_s: float, clearances: list[Clearance]) -> tuple[np.ndarray, Any]:
    """Either law, with the speed along the heading kept to what the barrier allows
    (the gathering law also backs off when blocked)."""
    pose = _poses(odom)
    m = odom.positions.shape[1]
    lo, hi = np.empty(len(clearances)), np.empty(len(clearances))
    for i, c in enumerate(clearances):
        heading = np.zeros(m)
        heading[:2] = math.cos(pose[i, POSE_THETA]), math.sin(pose[i, POSE_THETA])
        lo[i], hi[i] = safe_speeds(heading, c)
    if params.gather is not None:
        v, steer, state = car_gather_command(pose, uc[:, :2], params.gather, params.model,
                                             state, speed_limits=(lo, hi))
        wheel, steer = car_wheel_command(v, steer, params.model)
        return np.stack([wheel, steer], axis=1), state
    wheel, steer = car_control(pose, uc[:, :2], params.gains, params.model)
    r = params.model.wheel_radius_m
    return np.stack([np.clip(wheel * r, lo, hi) / r, steer], axis=1), None


def sim_params(config: Any) -> tuple[CarParams, CarControl]:
    return config.car, CarControl(CarGains(K1=config.K1, K2=config.K2), config.car)


def _describe(p: CarControl) -> dict[str, Any]:
    out: dict[str, Any] = {"K1": p.gains.K1, "K2": p.gains.K2, "law": p.law}
    if p.gather is not None:
        out.update(lookahead_s=p.gather.lookahead_s,
                   stop_m=p.gather.stop_radius_m(p.model))
    return out


KIND = Kind(
    name="car",
    doc="kinematic bicycle; command (ω_h rad/s, φ rad) = Q⁻¹(K1|Uc|, K2·wrap(arg Uc − θ)) "
        "(eqs. 49-50), or the gathering law; state [x, y, θ, v(, z)]; failsafe stop",
    control_params=control_params, control=control, command_layout=command_layout,
    body=Body(params=body_params, state_layout=state_layout, init=init, step=step,
              odometry=odometry, failsafe=failsafe, start=start, lead=lead, govern=govern),
    dims=(2, 3), sim_params=sim_params, sim_knobs=("K1", "K2", "car"),
    describe=_describe, control_apart=control_apart)
