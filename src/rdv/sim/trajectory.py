"""A whole-swarm run saved as a trajectory file (``.npz``), and read back.

:func:`save_trajectory` writes what ``rdv sim --save-trajectory FILE.npz`` writes;
:func:`read_trajectory` gives it back as a :class:`Trajectory` (plain numpy arrays, the
run's summary as a dict), so a notebook can plot a run made on the command line.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.comms.output import atomic_file

__all__ = ["Trajectory", "read_trajectory", "save_trajectory"]


@dataclass(frozen=True)
class Trajectory:
    """A saved run. Lengths in metres, times in seconds.

    steps (T,)             the recorded steps k (every ``record_every``-th, first and last)
    time_s (T,)            their sim times k·dt
    positions_m (T, N, M)  X_i at those steps
    diameter_m, dxm_m      per step 0..K (K + 1,): the swarm's diameter and d_xm (eq. 22)
    travelled_m (N,)       the path length of each agent
    dt_s                   the step
    summary                the run's summary (``rdv sim --json``'s document)
    states, controls, guidance   (T, N, S), (T, N, C), (T, N, M) for dynamical agents
                           (None for single integrators saved without them), with their
                           column names ``state_names``, ``control_names``
    """

    steps: np.ndarray
    time_s: np.ndarray
    positions_m: np.ndarray
    diameter_m: np.ndarray
    dxm_m: np.ndarray
    travelled_m: np.ndarray
    dt_s: float
    summary: dict[str, Any] = field(repr=False)
    states: np.ndarray | None = field(default=None, repr=False)
    controls: np.ndarray | None = field(default=None, repr=False)
    guidance: np.ndarray | None = field(default=None, repr=False)
    state_names: tuple[str, ...] = ()
    control_names: tuple[str, ...] = ()

    @property
    def converged(self) -> bool:
        return bool(self.summary.get("converged"))


def save_trajectory(result: Any, path: Path) -> Path:
    """Write a :class:`rdv.sim.core.SimResult` to ``path`` (``.npz``), whole or not at all."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ConfigError("save-trajectory", f"the file must end in .npz, got {path}")
    extra = {}
    if result.state_trajectory is not None:
        extra = dict(states=result.state_trajectory, state_names=np.array(result.state_names),
                     controls=result.control_trajectory,
                     control_names=np.array(result.control_names),
                     guidance=result.guidance_trajectory, effort=result.effort_m)
    with atomic_file(path) as tmp, open(tmp, "wb") as f:   # a file: numpy adds no suffix
        np.savez_compressed(f, steps=result.trajectory_steps, positions_m=result.trajectory_m,
                            dt_s=result.config.dt_s, diameter_m=result.diameter_m,
                            dxm_m=result.dxm_m, travelled_m=result.travelled_m,
                            summary_json=json.dumps(result.summary()),
                            **extra)
    return path


def read_trajectory(path: str | Path) -> Trajectory:
    """A trajectory file written by :func:`save_trajectory` (``rdv sim --save-trajectory``);
    ConfigError naming the file when it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ConfigError("trajectory", f"no such file: {path}") from None
    except (OSError, ValueError, EOFError) as err:
        raise ConfigError("trajectory", f"{path}: not a trajectory file ({err})") from None
    missing = {"steps", "positions_m", "dt_s", "summary_json"} - set(data)
    if missing:
        raise ConfigError("trajectory", f"{path}: not a trajectory file (no "
                          f"{', '.join(sorted(missing))})")
    dt = float(data["dt_s"])
    steps = data["steps"]
    return Trajectory(
        steps=steps, time_s=steps * dt, positions_m=data["positions_m"],
        diameter_m=data["diameter_m"], dxm_m=data["dxm_m"], travelled_m=data["travelled_m"],
        dt_s=dt, summary=json.loads(str(data["summary_json"])),
        states=data.get("states"), controls=data.get("controls"), guidance=data.get("guidance"),
        state_names=tuple(str(s) for s in data.get("state_names", ())),
        control_names=tuple(str(s) for s in data.get("control_names", ())))
