"""The whole-swarm simulator: N single-integrator agents running the priority protocol
(eq. 4) in one process, with the same guidance functions the agent processes use.

``run(config)`` is the entry point; ``world.sim_cli`` is its command-line shell.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agent.guidance import check_positions, swarm_guidance
from comms.config import ConfigError, field_float, field_int
from world import metrics
from world.dynamics import INTEGRATORS

__all__ = ["SimConfig", "SimResult", "StepInfo", "initial_positions", "load_positions", "run"]


@dataclass(frozen=True)
class SimConfig:
    """Parameters of one whole-swarm run. Lengths in metres, times in seconds.

    n_agents, dim    N agents in M dimensions. N is ignored when ``init_path`` is given;
                     M defaults to 2, or to the file's M (and must match it when given).
    box_m            side of the box [0, box]^M of the uniform random start.
    eps_m, L, gain   ε, L and the gain a_ij (scalar, every rank) of eq. 4.
    dt_s             integration step; the paper's "time steps" count these.
    delta_m          δ of eq. 26: converged when the diameter is ≤ δ.
    max_steps        give up after this many steps.
    seed             seed of numpy.random.default_rng for the start positions.
    init_path        optional .npy / .csv file of start positions, shape (N, M).
    integrator       "euler" (default, as the paper counts steps) or "rk4".
    stall_window_s   stop early, not converged, when the diameter has shrunk by less than
                     a relative 1e-9 over this much sim time (0 disables).
    record_every     keep every k-th state for the trajectory (0: only first and last).
    """

    n_agents: int = 200
    dim: int | None = None
    box_m: float = 30.0
    eps_m: float = 1.0
    L: int = 1
    gain: float = 1.0
    dt_s: float = 0.01
    delta_m: float = 0.1
    max_steps: int = 20_000
    seed: int = 0
    init_path: Path | None = None
    integrator: str = "euler"
    stall_window_s: float = 20.0
    record_every: int = 0

    def __post_init__(self) -> None:
        field_int(self.n_agents, "agents", min_value=1)
        if self.dim is not None:
            field_int(self.dim, "dim", min_value=1)
        field_float(self.box_m, "box", min_value=0.0, min_exclusive=True)
        field_float(self.eps_m, "eps", min_value=0.0)
        field_int(self.L, "L", min_value=1)
        field_float(self.gain, "gain", min_value=0.0, min_exclusive=True)
        field_float(self.dt_s, "dt", min_value=0.0, min_exclusive=True)
        field_float(self.delta_m, "delta", min_value=0.0, min_exclusive=True)
        field_int(self.max_steps, "max-steps", min_value=0)
        field_int(self.seed, "seed", min_value=0)
        field_float(self.stall_window_s, "stall-window", min_value=0.0)
        field_int(self.record_every, "record-every", min_value=0)
        if self.integrator not in INTEGRATORS:
            raise ConfigError("integrator", f"must be one of {sorted(INTEGRATORS)}, "
                              f"got {self.integrator!r}")


@dataclass(frozen=True)
class StepInfo:
    """What the progress callback sees after each step."""

    step: int
    time_s: float
    diameter_m: float
    dxm_m: float


@dataclass
class SimResult:
    """Outcome of a run. Series are sampled at steps 0..steps (length steps + 1)."""

    config: SimConfig
    converged: bool
    stalled: bool
    steps: int
    Tc_steps: int | None
    diameter_m: np.ndarray
    dxm_m: np.ndarray
    travelled_m: np.ndarray
    initial_m: np.ndarray
    final_m: np.ndarray
    trajectory_steps: np.ndarray = field(repr=False)
    trajectory_m: np.ndarray = field(repr=False)

    @property
    def Tc_time_s(self) -> float | None:
        return None if self.Tc_steps is None else self.Tc_steps * self.config.dt_s

    def summary(self) -> dict:
        """The machine-readable summary (JSON-ready)."""
        travel = metrics.travel_stats(self.travelled_m, self.initial_m, self.final_m)
        return {
            "converged": self.converged,
            "stalled": self.stalled,
            "steps": self.steps,
            "time_s": self.steps * self.config.dt_s,
            "dt_s": self.config.dt_s,
            "Tc_steps": self.Tc_steps,
            "Tc_time": self.Tc_time_s,
            "n_agents": int(self.initial_m.shape[0]),
            "dim": int(self.initial_m.shape[1]),
            "eps": self.config.eps_m,
            "L": self.config.L,
            "gain": self.config.gain,
            "delta": self.config.delta_m,
            "integrator": self.config.integrator,
            "seed": self.config.seed,
            "dxm_initial": float(self.dxm_m[0]),
            "dxm_max": float(self.dxm_m.max()),
            "diameter_initial": float(self.diameter_m[0]),
            "diameter_final": float(self.diameter_m[-1]),
            "dL": travel.dL_m,
            "Delta": travel.Delta_m,
            "meeting_point": travel.meeting_point_m.tolist(),
            "centroid_initial": travel.centroid_initial_m.tolist(),
            "meeting_offset": travel.offset_m,
        }


def load_positions(path: Path, dim: int | None = None) -> np.ndarray:
    """Start positions from a .npy or .csv file, shape (N, M); ConfigError if unusable."""
    where = "init"
    if not path.is_file():
        raise ConfigError(where, f"no such file: {path}")
    try:
        if path.suffix.lower() == ".npy":
            arr = np.load(path, allow_pickle=False)
        elif path.suffix.lower() == ".csv":
            arr = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        else:
            raise ConfigError(where, f"{path}: unsupported file type {path.suffix!r} "
                              "(use .npy or .csv)")
    except ConfigError:
        raise
    except (ValueError, OSError, EOFError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(where, f"{path}: cannot read positions ({first})") from None
    if arr.ndim != 2:
        raise ConfigError(where, f"{path}: positions must have shape (N, M); got {arr.shape}")
    if dim is not None and arr.shape[1] != dim:
        raise ConfigError(where, f"{path}: has M = {arr.shape[1]} columns but --dim is {dim}")
    if arr.shape[0] < 1:
        raise ConfigError(where, f"{path}: holds no positions")
    try:
        return check_positions(arr, str(path))
    except ValueError as err:
        raise ConfigError(where, str(err)) from None


def initial_positions(config: SimConfig) -> np.ndarray:
    """Uniform random positions in [0, box]^M from default_rng(seed), or the init file."""
    if config.init_path is not None:
        return load_positions(Path(config.init_path), config.dim)
    rng = np.random.default_rng(config.seed)
    return rng.uniform(0.0, config.box_m, size=(config.n_agents, config.dim or 2))


def run(config: SimConfig, initial_m: np.ndarray | None = None,
        on_step: Callable[[StepInfo], None] | None = None) -> SimResult:
    """Integrate Ẋ_i = Uc_i until the diameter is ≤ δ, the swarm stalls, or max_steps."""
    X = initial_positions(config) if initial_m is None else check_positions(initial_m)
    X = X.copy()
    n = X.shape[0]
    dt, eps, L, gain = config.dt_s, config.eps_m, config.L, config.gain
    step_fn = INTEGRATORS[config.integrator]

    def field_uc(pos: np.ndarray) -> np.ndarray:
        return swarm_guidance(pos, eps, L, gain).uc

    sg = swarm_guidance(X, eps, L, gain)
    diam = [metrics.diameter(X)]
    dxm = [metrics.dxm_from_nearest(sg.distances[:, 0], eps)] if n > 1 else [0.0]
    travelled = np.zeros(n)
    initial = X.copy()
    rec_steps, rec = [0], [X.copy()]
    stall_steps = math.ceil(config.stall_window_s / dt) if config.stall_window_s > 0 else 0

    step = 0
    stalled = False
    converged = diam[0] <= config.delta_m
    while not converged and step < config.max_steps and n > 1:
        X_new = step_fn(field_uc, X, dt, sg.uc)
        move = X_new - X
        travelled += np.sqrt((move * move).sum(axis=1))
        X = X_new
        step += 1
        sg = swarm_guidance(X, eps, L, gain)
        diam.append(metrics.diameter(X))
        dxm.append(metrics.dxm_from_nearest(sg.distances[:, 0], eps))
        if config.record_every and step % config.record_every == 0:
            rec_steps.append(step)
            rec.append(X.copy())
        if on_step is not None:
            on_step(StepInfo(step, step * dt, diam[-1], dxm[-1]))
        converged = diam[-1] <= config.delta_m
        if stall_steps and step >= stall_steps:
            before = diam[-1 - stall_steps]
            stalled = not converged and before - diam[-1] <= 1e-9 * before
            if stalled:
                break
    if rec_steps[-1] != step:
        rec_steps.append(step)
        rec.append(X.copy())
    diam_arr = np.asarray(diam)
    return SimResult(
        config=config,
        converged=bool(converged),
        stalled=stalled,
        steps=step,
        Tc_steps=metrics.convergence_index(diam_arr, config.delta_m),
        diameter_m=diam_arr,
        dxm_m=np.asarray(dxm),
        travelled_m=travelled,
        initial_m=initial,
        final_m=X,
        trajectory_steps=np.asarray(rec_steps),
        trajectory_m=np.stack(rec),
    )
