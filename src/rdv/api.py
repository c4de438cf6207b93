"""The Python API: whole-swarm runs of the rendezvous protocol from a notebook or a script.

Every name here is also a top-level name of the package (``rdv.simulate``)::

    import rdv

    result = rdv.simulate(n_agents=200, eps_m=1.0, L=1, seed=0)   # eqs. 3-4, Euler
    result.converged, result.Tc_time_s, result.summary()["dxm_max"]

    ten = rdv.simulate_scenario("ten")          # a scenario's swarm, in one process
    traj = rdv.read_trajectory("run.npz")       # what `rdv sim --save-trajectory` wrote
    rec = rdv.read_recording("run.rrd")         # what `rdv sim --rrd` or `rdv up` recorded

The symbols are the paper's: N agents X_i in M dimensions; each follows its L priority
neighbours (those outside the priority zone of radius ε first, eq. 3) with the guidance
Uc_i = Σ_j a_ij (Xp_ij − X_i) (eq. 4); the run has converged when the swarm's diameter
has stayed ≤ δ for ``hold_s`` (eq. 26); d_xm is eq. 22's largest distance from an agent
to its nearest neighbour outside ε. Lengths are metres, times seconds.

What the simulator is: every agent in one process, stepped every dt with the very
guidance, controllers and bodies of the agent and world processes (:mod:`rdv.sim.core`).
Settings that make a run meaningless (L ≥ N, a step dt at which the sampled eq. 4
diverges) and runs that diverged or stalled are said plainly: each is one sentence in
``result.warnings`` and in ``result.summary()["warnings"]``, and is also issued as a
:class:`SettingsWarning` (before the run for the settings, after it for the outcome).
Bad values raise :class:`ConfigError`, one line naming the field.

``rdv sim`` and ``rdv paper`` are thin shells over :func:`simulate`,
:func:`simulate_scenario` and :func:`reproduce_paper`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError, SettingsWarning
from rdv.scenario import Scenario, load_scenario
from rdv.sim.checks import outcome_warnings, settings_warnings
from rdv.sim.core import SimConfig, SimResult, StepInfo, initial_positions, run
from rdv.sim.scenario import config_from_scenario
from rdv.sim.trajectory import Trajectory, read_trajectory, save_trajectory

__all__ = ["ConfigError", "Recording", "Scenario", "SettingsWarning", "SimConfig",
           "SimResult", "StepInfo", "Trajectory", "load_scenario", "read_recording",
           "read_trajectory", "reproduce_paper", "save_recording", "save_trajectory",
           "simulate", "simulate_scenario"]

Progress = Callable[[StepInfo], None]


def simulate(config: SimConfig | None = None, /, *, initial_m: np.ndarray | None = None,
             initial_state: np.ndarray | None = None, progress: Progress | bool | None = None,
             **fields: Any) -> SimResult:
    """Run a whole swarm until it converges, stalls, diverges or reaches ``max_steps``.

    ``config`` is a :class:`SimConfig`, or give its fields by name (the defaults: N = 200
    single integrators uniform in a 30 m box, ε = 1 m, L = 1, a = 1/s, dt = 0.02 s,
    δ = 0.1 m)::

        simulate(n_agents=50, eps_m=0.5, L=2, gain=1.0, dt_s=0.02, delta_m=0.1, seed=3)
        simulate(dynamics="double_integrator", Kd=150.0, b=2.0)      # NADF, eqs. 34-36
        simulate(SimConfig(n_agents=2400), record_every=10)          # a config, amended

    initial_m (N, M): start positions X_i(0) in m (default: the config's: its start
    poses, init file, or uniform random in [0, box]^M from ``seed``). initial_state: the
    rest of each body's start state (see :func:`rdv.sim.core.run`). ``record_every=k``
    keeps every k-th step's positions, states, controls and guidance in the result
    (``trajectory_m`` (T, N, M)); 0 keeps the first and last only. progress: a function
    called with a :class:`StepInfo` (step, t, diameter, d_xm) after every step, or True
    for a progress bar on stderr.

    Returns a :class:`SimResult`: ``converged``, ``Tc_steps`` / ``Tc_time_s`` (the first
    step from which the diameter stays ≤ δ), the per-step ``diameter_m`` and ``dxm_m``,
    ``travelled_m`` per agent, ``final_m``, and ``summary()``, the JSON document of
    ``rdv sim --json``.
    """
    cfg = SimConfig(**fields) if config is None else replace(config, **fields) \
        if fields else config
    X = initial_positions(cfg) if initial_m is None else np.asarray(initial_m, np.float64)
    for text in settings_warnings(cfg, int(X.shape[0]) if X.ndim == 2 else 0):
        warnings.warn(text, SettingsWarning, stacklevel=2)
    on_step, close = _progress(progress, cfg.max_steps, int(X.shape[0]) if X.ndim == 2 else 0)
    try:
        result = run(cfg, X, on_step, initial_state=initial_state)
    finally:
        close()
    for text in outcome_warnings(result):
        warnings.warn(text, SettingsWarning, stacklevel=2)
    return result


def simulate_scenario(scenario: Scenario | str | Path, /, *,
                      progress: Progress | bool | None = None, **overrides: Any) -> SimResult:
    """Run a scenario's swarm in the simulator: its agents (kind, ε, L, gains a, control
    table, start poses), its bodies' table, its world step dt and its convergence (δ,
    hold, and the timeout as a step limit), as ``rdv up`` would run them as processes.

    ``scenario``: a :class:`Scenario`, a TOML file, or a shipped scenario's name
    (``"ten"``). ``overrides``: :class:`SimConfig` fields the scenario does not set
    (``max_steps``, ``record_every``, ``stall_window_s``, ...). What the simulator leaves
    out (the network impairment, the agents' own control rates, late joins) is said in
    ``result.warnings``, first. Swarms that mix kinds or settings, or fly MAVLink
    vehicles, raise ConfigError (run them with ``rdv up``).
    """
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    config, left_out = config_from_scenario(scn, **overrides)
    notes = tuple(f"{scn.source} is not simulated in full: {what}" for what in left_out)
    for text in notes:
        warnings.warn(text, SettingsWarning, stacklevel=2)
    result = simulate(config, progress=progress)
    result.warnings = notes + result.warnings
    return result


def _progress(progress: Progress | bool | None, total: int, n_agents: int = 0
              ) -> tuple[Progress | None, Callable[[], None]]:
    """The progress bar (``progress=True``), and until the first step is done a line on
    stderr after 1 s and every 5 s after that: a large swarm's set-up (its start states,
    the compiled kernels, the first k-d tree and guidance) can take a minute."""
    if progress is None or progress is False:
        return None, lambda: None
    if progress is not True:
        return progress, lambda: None
    import sys
    import threading
    import time

    from tqdm import tqdm

    bar = tqdm(total=total, desc="rdv sim", unit="step", file=sys.stderr, disable=None,
               mininterval=0.5, leave=False)
    started = threading.Event()
    t0 = time.monotonic()

    def say_setting_up() -> None:
        wait_s = 1.0
        while not started.wait(wait_s):
            bar.write(f"rdv sim: setting up {n_agents:,} agents (start states, compiled "
                      f"kernels, the first k-d tree and guidance): "
                      f"{time.monotonic() - t0:.0f} s so far", file=sys.stderr)
            wait_s = 5.0

    threading.Thread(target=say_setting_up, name="rdv-sim-setup", daemon=True).start()

    def on_step(info: StepInfo) -> None:
        started.set()
        bar.update(1)
        if info.step % 50 == 0:
            bar.set_postfix(diameter=f"{info.diameter_m:.3g}", dxm=f"{info.dxm_m:.3g}")

    def close() -> None:
        started.set()
        bar.close()

    return on_step, close


# --------------------------------------------------------------------------- recordings


@dataclass(frozen=True)
class Recording:
    """A Rerun recording read back (``rdv sim --rrd``, ``rdv up``, ``rdv monitor --rrd``).

    ``entities`` maps each entity path (``/map/agents``, ``/metrics/diameter``, ...; the
    layout is in :mod:`rdv.monitor.rerun_log`) to its columns: ``"sim_time"`` (sim s) and
    ``"<Archetype>:<component>"`` rows in file order, ``"static:..."`` for static ones.
    Rerun stores positions as float32.
    """

    path: Path
    entities: dict[str, dict[str, list]]

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """(t (T,) sim s, values (T, K)) of a plotted series, e.g. ``"/metrics/diameter"``."""
        cols = self._entity(entity)
        if "Scalars:scalars" not in cols:
            raise KeyError(f"{entity} holds no scalars (it has {sorted(cols)})")
        t = np.asarray(cols.get("sim_time", []), dtype=np.float64)
        return t, np.asarray(cols["Scalars:scalars"], dtype=np.float64).reshape(len(t), -1)

    def points(self, entity: str = "/map/agents") -> tuple[np.ndarray, list[np.ndarray]]:
        """(t (T,) sim s, [positions (N_k, 2 or 3) m per time]) of a point cloud."""
        cols = self._entity(entity)
        key = next((k for k in cols if k.endswith(":positions") and not
                    k.startswith("static:")), None)
        if key is None:
            raise KeyError(f"{entity} holds no positions (it has {sorted(cols)})")
        t = np.asarray(cols.get("sim_time", []), dtype=np.float64)
        return t, [np.asarray(p, dtype=np.float64) for p in cols[key]]

    def _entity(self, entity: str) -> dict[str, list]:
        key = entity if entity.startswith("/") else f"/{entity}"
        if key not in self.entities:
            raise KeyError(f"{self.path} has no entity {key}")
        return self.entities[key]


def read_recording(path: str | Path) -> Recording:
    """A recording's contents (the whole file, through Rerun's own reader)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("recording", f"no such file: {p}")
    from rdv.monitor.rerun_log import read_recording as read

    try:
        return Recording(p, read(p))
    except (OSError, ValueError, RuntimeError) as err:
        raise ConfigError("recording", f"{p}: not a Rerun recording "
                          f"({str(err).splitlines()[0] if str(err) else type(err).__name__})"
                          ) from None


def save_recording(result: SimResult, path: str | Path) -> Path:
    """Write a run kept with ``record_every`` > 0 as a Rerun recording (``.rrd``)."""
    from rdv.comms.output import check_output_path
    from rdv.monitor.rerun_log import save_sim_rrd

    p = check_output_path(path, "recording", suffix=".rrd")
    assert p is not None
    return save_sim_rrd(result, p)


# --------------------------------------------------------------------------- the paper


def reproduce_paper(names: Sequence[str] = (), out_dir: str | Path = "out/paper", *,
                    quick: bool = False, progress: bool = True,
                    rrd: str | Path | None = None) -> Path:
    """Re-run the paper's experiments (``names``; default all, in report order: see
    :data:`rdv.paper.registry.EXPERIMENTS`) and write ``out_dir/report.md`` with their
    figures, the paper's values beside the measured ones and a verdict per claim; returns
    the report's path. ``quick``: reduced settings (under a minute for all). ``rrd``:
    also record the runs behind the figures as ``<rrd stem>.<experiment>-<k>.rrd``."""
    from rdv.comms.output import check_output_dir, check_output_path
    from rdv.paper.framework import write_report
    from rdv.paper.registry import EXPERIMENTS, PREAMBLE

    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise ConfigError("NAME", f"unknown experiment(s) {', '.join(unknown)}; choose "
                          f"from {', '.join(EXPERIMENTS)}")
    rrd_path = None if rrd is None else check_output_path(rrd, "--rrd", suffix=".rrd")
    out = check_output_dir(out_dir, "--out")      # made last: nothing is made on an error
    chosen = [EXPERIMENTS[n] for n in (names or EXPERIMENTS)]
    return write_report(chosen, out, quick, preamble=PREAMBLE, progress=progress,
                        rrd=rrd_path)
