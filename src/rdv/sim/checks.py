"""What makes a whole-swarm run meaningless, said plainly before it starts or after it ends.

* :func:`settings_warnings` — settings a run accepts but that do not mean what they say:
  L ≥ N (every agent then follows all N − 1 others, the conventional all-to-all protocol),
  and an integration step dt at which the sampled eq. 4 can overshoot and diverge.
* :func:`outcome_warnings` — a run that diverged or stalled, in one sentence each.
* :func:`check_memory` — a ConfigError, before anything is allocated, when a run of N
  agents needs more memory than the machine has free (instead of a MemoryError later).

The step bound (single integrators): agent i moves by dt·Σ_j a_ij (Xp_ij − X_i), so the
sampled swarm is X_{k+1} = (I − dt·(D − A)) X_k with D = diag(Σ_j a_ij). By Gershgorin,
every eigenvalue of dt·(D − A) lies in the disc of centre and radius r = dt·max_i Σ_j a_ij,
and the step contracts every mode when that disc lies in the method's region of absolute
stability: r ≤ 1 for Euler, r ≤ 1.39 for RK4 (the largest such disc, found numerically).
Beyond it two agents that follow each other (L = 1), whose gap the Euler step multiplies
by 1 − 2·a·dt, move apart.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

from rdv.comms.config import ConfigError

if TYPE_CHECKING:                 # rdv.sim.core.run calls these: no import cycle at run time
    from rdv.sim.core import SimConfig, SimResult

__all__ = ["STEP_LIMITS", "check_memory", "outcome_warnings", "settings_warnings"]

# r = dt·Σ a at which the sampled single integrator stops being a contraction.
STEP_LIMITS = {"euler": 1.0, "rk4": 1.39}
_METHOD = {"euler": "Euler", "rk4": "RK4"}

# Bytes per agent (and per agent and coordinate) that a run holds at once: measured
# peak RSS of `rdv sim --max-steps 2` at N = 1e5..3e6 (guidance buffers, k-d tree,
# bodies, series), rounded up.
_BYTES_PER_AGENT = 600
_BYTES_PER_AGENT_AND_L = 40


def settings_warnings(config: SimConfig, n_agents: int) -> tuple[str, ...]:
    """One sentence per setting that does not mean what it says, for N agents."""
    out = []
    if config.graph is None and config.L >= n_agents:
        out.append(f"L = {config.L} ≥ N = {n_agents}: every agent follows all the "
                   f"{n_agents - 1} others (the conventional all-to-all protocol); L is in "
                   f"effect {n_agents - 1}")
    if config.dynamics == "single_integrator" and config.graph is None:
        links = min(config.L, n_agents - 1)
        r = config.dt_s * config.gain * links
        limit = STEP_LIMITS.get(config.integrator)
        if limit is not None and r > limit:
            out.append(f"dt·a·L = {config.dt_s:g}·{config.gain:g}·{links} = {r:.3g} > "
                       f"{limit:g}: the {_METHOD[config.integrator]} step of eq. 4 "
                       f"overshoots and can diverge (it contracts for dt ≤ "
                       f"{limit / (config.gain * links):.3g} s)")
    return tuple(out)


def outcome_warnings(result: SimResult) -> tuple[str, ...]:
    """One sentence when the run diverged or stalled."""
    d = result.diameter_m
    if result.diverged:
        final = float(d[-1])
        grown = "became infinite or NaN" if not math.isfinite(final) else \
            f"grew from {float(d[0]):.3g} m to {final:.3g} m"
        return (f"the run diverged at step {result.steps}: the diameter {grown}; its "
                "figures mean nothing (a smaller dt, or smaller gains)",)
    if result.stalled:
        return (f"the run stalled at step {result.steps}: the diameter stopped shrinking "
                f"at {float(d[-1]):.3g} m (δ = {result.config.delta_m:g} m); the agents no "
                "longer close in",)
    return ()


def _available_bytes() -> int | None:
    """MemAvailable (Linux), else the free physical pages, else None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(config: SimConfig, n_agents: int, dim: int, flag: str = "agents") -> None:
    """ConfigError (naming ``flag``) when N agents need more memory than is free now.

    The estimate: the run's working set (per agent, and per agent and neighbour) and the
    recorded frames (every ``record_every``-th step's state, control and guidance)."""
    available = _available_bytes()
    if available is None:
        return
    links = min(config.L, n_agents - 1)
    need = n_agents * (_BYTES_PER_AGENT + _BYTES_PER_AGENT_AND_L * links)
    if config.record_every:
        frames = config.max_steps // config.record_every + 2
        need += frames * n_agents * 8 * (5 * dim + 4)
    if need > available:
        raise ConfigError(flag, f"{n_agents:,} agents need about {need / 2**30:.1f} GiB and "
                          f"{available / 2**30:.1f} GiB are free: fewer agents"
                          + (", or a larger --record-every" if config.record_every else ""))
