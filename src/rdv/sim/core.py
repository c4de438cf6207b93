"""The whole-swarm simulator: N agents running the rendezvous guidance (eq. 4) in one
process, with single-integrator, double-integrator (eqs. 33-36), car-like (eqs. 47-50)
or point-mass aircraft (eqs. 57-64) bodies.

It uses the very functions the agent and world processes use: the guidance of
:mod:`rdv.math.guidance`, the controllers of :mod:`rdv.math.control` and the bodies of
:mod:`rdv.math.dynamics`. Each step is a sampled-data loop, as in the processes: every agent
measures its own state, hears (possibly delayed) positions of the others, computes its
guidance and its control, and the bodies integrate that control held over the step.

Options beyond the paper's protocol (section V): a fixed directed communication graph
instead of the nearest-neighbour choice (``graph``; ``"cycle"`` is Fig. 19), a delay on
what agents hear of each other, per-component actuator saturation, external drift
forces, and a leader driven along a path (cooperative tracking, Fig. 30). Beyond the
paper: bodies with a size (contacts are counted) and a separation the agents keep
(:mod:`rdv.math.separation`), judged "gathered" (:func:`rdv.math.metrics.gathered`).

``run(config)`` is the entry point; ``rdv.cli.sim`` is its command-line shell.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdv.comms.config import ConfigError, field_float, field_int
from rdv.kinds import KINDS, InitialPose, Kind, OdomRows
from rdv.math import metrics
from rdv.math.control import AircraftGains
from rdv.math.dynamics import INTEGRATORS, CarParams, PointMassAircraftParams, rk4_step
from rdv.math.guidance import check_positions, guidance_and_neighbours, swarm_guidance
from rdv.math.separation import (
    Separation,
    keep_distance_m,
    keep_separation,
    swarm_clearances,
)
from rdv.sim import checks

__all__ = [
    "DYNAMICS",
    "LEADER_PATHS",
    "SimConfig",
    "SimResult",
    "StepInfo",
    "initial_positions",
    "leader_state",
    "load_array",
    "load_graph",
    "load_positions",
    "resolve_graph",
    "run",
]

# The kinds the simulator runs: those with a body it can integrate (rdv.kinds).
DYNAMICS = tuple(name for name, kind in KINDS.items()
                 if kind.body is not None and kind.sim_params is not None)
LEADER_PATHS = ("linear", "sine")
_OLD_NAMES = {"single": "single_integrator", "double": "double_integrator"}

Graph = tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class SimConfig:
    """Parameters of one whole-swarm run. Lengths in metres, times in seconds.

    n_agents, dim    N ≥ 2 agents in M dimensions. N is ignored when ``init_path`` is given;
                     M defaults to 2 (3 for the aircraft), or to the file's M (and must
                     match it when given). Cars need M = 2, aircraft M = 3.
    box_m            side of the box [0, box]^M of the uniform random start.
    eps_m, L, gain   ε, L and the gain a_ij (scalar, every rank) of eq. 4.
    dt_s             integration step, which is also the control period; the paper's
                     "time steps" count these.
    delta_m          δ of eq. 26: converged when the diameter is ≤ δ ...
    hold_s           ... and has stayed ≤ δ for this long (None: 0 for single
                     integrators, which cannot overshoot, 2 s for the other bodies).
    max_steps        give up after this many steps.
    seed             seed of numpy.random.default_rng for the start positions.
    init_path        optional .npy / .csv file of start positions, shape (N, M).
    integrator       single integrators only: "euler" (default, as the paper counts
                     steps) or "rk4". Other bodies use their own exact/RK4 steps.
    stall_window_s   stop early, not converged, when the diameter has shrunk by less than
                     a relative 1e-9 over this much sim time (0 disables; never with a
                     leader, whose swarm is meant to keep moving).
    record_every     keep every k-th state for the trajectory (0: only first and last).

    dynamics         the kind of every agent (rdv.kinds): "single_integrator" (Ẋ = Uc),
                     "double_integrator" (Ẍ = U, eqs. 34-36), "car" (eqs. 47-50) or
                     "pointmass_aircraft" (eqs. 57-64). Its body and controller are the
                     ones the world and the agent processes use, with their state layout.
    b, Kd            double integrator: damping b (1/s) and NADF K_d (1/s; 0 = eq. 34).
    K1, K2           car: vc = K1·|Uc|, turn rate K2·wrap(arg Uc − θ) (eq. 50).
    saturation       single/double: per-component actuator limit |U_k| ≤ this (None: off).
    drift            single/double: external drift, a velocity (single) or a force per
                     unit mass (double), one row per agent (N, M) or one row for all.
    delay_s          agents hear the others' positions this many seconds old (rounded to
                     whole steps); before t = 0 they hear the start positions.
    graph            None: the priority nearest-neighbour protocol (eq. 4). "cycle":
                     agent i follows agent i+1 mod N (Fig. 19). A path: a graph file
                     (see load_graph). Or a tuple of out-neighbour tuples, one per agent.
                     With a graph, agent i uses all of its graph neighbours (L = |N(i)|).
    leader_path      None, "linear" or "sine": the last agent (index N−1) is driven along
                     X0 + (v·t, 0, ...) or X0 + (v·t, A·sin(2πt/T), 0, ...) and ignores
                     its guidance; the others track it (Fig. 30).
    leader_speed_mps, leader_amplitude_m, leader_period_s   v, A, T of that path.
    heading_rad      cars and aircraft: initial heading θ / ψ of every agent.
    airspeed_mps     aircraft: initial airspeed v (level flight, trimmed).
    car              car geometry and limits (the same for body and controller model).
    aircraft, aircraft_gains   point-mass aircraft body and gradient-law gains/limits.
    diverge_factor   stop, diverged, when the diameter exceeds this × its initial value
                     (or when, over a stall window, it grew and ended above its initial
                     value: the swarm spreads out).
    dxm_every_s      with a fixed graph or a delay the guidance does not yield d_xm for
                     free, so d_xm is evaluated every this many seconds of sim time and
                     held in between (0: every step).
    control, body    the kind's own control and body parameters, as rdv.kinds parses a
                     scenario's ``control`` and ``[world.bodies.<kind>]`` tables (None:
                     made from b, Kd, K1, K2, saturation, drift, car, aircraft,
                     aircraft_gains and airspeed_mps, which are then not used).
    start            start poses, one per agent (a scenario's): they set N, M and each
                     body's start state (kind.body.init), in place of n_agents, box_m,
                     seed, init_path, heading_rad and run()'s initial state.

    Bodies with a size (beyond the paper; all None / 0: the paper's point model):
    radius_m         each body's radius r, m: one for all, or one per agent. Two bodies
                     closer than r_i + r_j are in contact (counted, once per pair and
                     episode).
    gap_m            the gap s the agents keep between their bodies, m (None: they keep
                     none): each keeps D = 2·max r + s to every agent it hears, the graph's
                     or not (rdv.math.separation); needs ε > D with the protocol.
    keep_rate_per_s  the barrier rate γ of that separation, 1/s (γ·dt < 1).
    gather_radius_m  with a size or a gap, convergence is "gathered": every body within
                     this radius of one common centre and no contact, held for hold_s
                     (None: rdv.math.metrics.gathering_radius_m(N, D)); δ is then unused.
    settle_s         after convergence, keep running this long (sim s), to see what the
                     swarm does once it has met; Tc is then the start of the first hold
                     (0: stop at convergence).
    """

    n_agents: int = 200
    dim: int | None = None
    box_m: float = 30.0
    eps_m: float = 1.0
    L: int = 1
    gain: float = 1.0
    dt_s: float = 0.02
    delta_m: float = 0.1
    max_steps: int = 20_000
    seed: int = 0
    init_path: Path | None = None
    integrator: str = "euler"
    stall_window_s: float = 20.0
    record_every: int = 0
    dynamics: str = "single_integrator"
    b: float = 2.0
    Kd: float = 0.0
    K1: float = 0.5
    K2: float = 4.0
    saturation: float | None = None
    drift: tuple[tuple[float, ...], ...] | None = None
    delay_s: float = 0.0
    graph: str | Path | Graph | None = None
    leader_path: str | None = None
    leader_speed_mps: float = 0.2
    leader_amplitude_m: float = 1.0
    leader_period_s: float = 10.0
    hold_s: float | None = None
    heading_rad: float = 0.0
    airspeed_mps: float = 20.0
    car: CarParams = field(default_factory=CarParams)
    aircraft: PointMassAircraftParams = field(default_factory=PointMassAircraftParams)
    aircraft_gains: AircraftGains = field(default_factory=AircraftGains)
    diverge_factor: float = 1e3
    dxm_every_s: float = 0.1
    control: Any = None
    body: Any = None
    start: tuple[InitialPose, ...] | None = None
    radius_m: float | tuple[float, ...] = 0.0
    gap_m: float | None = None
    keep_rate_per_s: float = 2.0
    gather_radius_m: float | None = None
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        field_int(self.n_agents, "agents", min_value=2)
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
        if self.dynamics in _OLD_NAMES:
            raise ConfigError("dynamics", f"{self.dynamics!r} is now called "
                              f"{_OLD_NAMES[self.dynamics]!r} (one name per kind everywhere)")
        if self.dynamics not in DYNAMICS:
            raise ConfigError("dynamics", f"must be one of {list(DYNAMICS)}, "
                              f"got {self.dynamics!r}")
        field_float(self.b, "b", min_value=0.0)
        field_float(self.Kd, "Kd", min_value=0.0)
        field_float(self.K1, "K1", min_value=0.0, min_exclusive=True)
        field_float(self.K2, "K2", min_value=0.0, min_exclusive=True)
        if self.saturation is not None:
            field_float(self.saturation, "saturation", min_value=0.0, min_exclusive=True)
        field_float(self.delay_s, "delay", min_value=0.0)
        if self.leader_path is not None and self.leader_path not in LEADER_PATHS:
            raise ConfigError("leader-path", f"must be one of {list(LEADER_PATHS)}, "
                              f"got {self.leader_path!r}")
        field_float(self.leader_speed_mps, "leader-speed")
        field_float(self.leader_amplitude_m, "leader-amplitude")
        field_float(self.leader_period_s, "leader-period", min_value=0.0, min_exclusive=True)
        if self.hold_s is not None:
            field_float(self.hold_s, "hold", min_value=0.0)
        field_float(self.heading_rad, "heading")
        field_float(self.airspeed_mps, "airspeed", min_value=0.0, min_exclusive=True)
        field_float(self.diverge_factor, "diverge-factor", min_value=1.0, min_exclusive=True)
        field_float(self.dxm_every_s, "dxm-every", min_value=0.0)
        for r in np.atleast_1d(np.asarray(self.radius_m, dtype=np.float64)):
            field_float(float(r), "radius", min_value=0.0)
        if self.gap_m is not None:
            field_float(self.gap_m, "gap", min_value=0.0)
        field_float(self.keep_rate_per_s, "keep-rate", min_value=0.0, min_exclusive=True)
        if self.gather_radius_m is not None:
            field_float(self.gather_radius_m, "gather-radius", min_value=0.0)
        field_float(self.settle_s, "settle", min_value=0.0)
        self._check_combinations()

    def _check_combinations(self) -> None:
        dyn, kind = self.dynamics, self.kind
        control = self.kind_params()[1]
        if self.integrator != "euler" and (dyn != "single_integrator" or self.delay_s > 0.0
                                           or self.body is not None
                                           or self.saturation is not None
                                           or self.drift is not None or self.leader_path):
            raise ConfigError("integrator", "rk4 is only for single integrators without "
                              "delay, saturation, drift or leader (the other runs are "
                              "sampled-data loops: the control is held over each step)")
        for name, value in (("saturation", self.saturation), ("drift", self.drift)):
            if value is not None and name not in kind.sim_knobs:
                raise ConfigError(name, f"applies to single and double integrators, "
                                  f"not to --dynamics {dyn}")
        if self.dim is not None and self.dim not in kind.dims:
            raise ConfigError("dim", f"--dynamics {dyn} needs M in {list(kind.dims)}, "
                              f"got {self.dim}")
        if kind.body.lead is None and self.leader_path is not None:
            raise ConfigError("leader-path", f"is not supported for {dyn}")
        if kind.check_period is not None:
            kind.check_period(control, self.dt_s)
        if self.start is not None and len(self.start) < 2:
            raise ConfigError("start", f"has {len(self.start)} pose(s); a rendezvous needs at "
                              "least 2 agents")
        if self.drift is not None:
            arr = np.asarray(self.drift, dtype=np.float64)
            if arr.ndim != 2 or not np.isfinite(arr).all():
                raise ConfigError("drift", f"must be finite rows (N, M) or (1, M); got shape "
                                  f"{arr.shape}")
        if self.gap_m is not None:
            if self.keep_rate_per_s * self.dt_s >= 1.0:
                raise ConfigError("keep-rate", f"γ·dt = {self.keep_rate_per_s * self.dt_s:.3g}"
                                  " ≥ 1: the sampled barrier would overshoot")
            if self.graph is None and not self.eps_m > self.keep_m:
                raise ConfigError("eps", f"ε = {self.eps_m:g} m must exceed the distance the "
                                  f"agents keep, D = {self.keep_m:g} m (agents held D apart "
                                  "would follow each other and stand still)")
        if isinstance(self.graph, str | Path) and str(self.graph) != "cycle" \
                and not Path(self.graph).is_file():
            raise ConfigError("graph", f"must be 'cycle' or a graph file; no such file: "
                              f"{self.graph}")

    @property
    def kind(self) -> Kind:
        return KINDS[self.dynamics]

    def kind_params(self) -> tuple[Any, Any]:
        """(body, control) parameters of the kind: ``body`` and ``control`` when given,
        else made from the flat parameters."""
        body, control = self.kind.sim_params(self)
        return (body if self.body is None else self.body,
                control if self.control is None else self.control)

    @property
    def default_dim(self) -> int:
        return 2 if 2 in self.kind.dims else self.kind.dims[0]

    @property
    def hold_time_s(self) -> float:
        if self.hold_s is not None:
            return self.hold_s
        return 0.0 if self.dynamics == "single_integrator" else 2.0

    @property
    def delay_steps(self) -> int:
        return round(self.delay_s / self.dt_s)

    @property
    def sized(self) -> bool:
        """Bodies with a size or a separation: judged "gathered", not by δ."""
        return self.gap_m is not None or bool(np.any(np.asarray(self.radius_m) > 0.0))

    def radii(self, n: int) -> np.ndarray:
        """Each body's radius (N,) m."""
        r = np.asarray(self.radius_m, dtype=np.float64).reshape(-1)
        if r.size == 1:
            return np.full(n, float(r[0]))
        if r.size != n:
            raise ConfigError("radius", f"needs one radius or one per agent ({n}); got "
                              f"{r.size}")
        return r.copy()

    @property
    def keep_m(self) -> float:
        """D = 2·max r + s, the centre distance the agents keep (m; 0 without a gap)."""
        return 0.0 if self.gap_m is None else keep_distance_m(self.radius_m, self.gap_m)

    @property
    def separation(self) -> Separation | None:
        return (None if self.gap_m is None else
                Separation(keep_m=max(self.keep_m, 1e-12), rate_per_s=self.keep_rate_per_s))

    def gather_limit_m(self, n: int) -> float:
        """R_g for N bodies: the given radius, or the default of N and D (for a swarm
        that keeps no gap, D = the largest r_i + r_j)."""
        if self.gather_radius_m is not None:
            return self.gather_radius_m
        return metrics.gathering_radius_m(n, keep_distance_m(self.radii(n), self.gap_m or 0.0))


@dataclass(frozen=True)
class StepInfo:
    """What the progress callback sees after each step."""

    step: int
    time_s: float
    diameter_m: float
    dxm_m: float


@dataclass
class SimResult:
    """Outcome of a run. Series are sampled at steps 0..steps (length steps + 1).

    effort_m: per step, the largest |component| of any agent's applied control (after
    saturation; the leader excluded), in the body's control units. command_max: the
    same before saturation. tracking_error_m: with a leader, the largest distance of a
    follower from the leader per step (else None).

    Recorded at ``trajectory_steps``: positions ``trajectory_m`` (T, N, M), full body
    states ``state_trajectory`` (T, N, S) with columns ``state_names``, applied controls
    ``control_trajectory`` (T, N, C) with columns ``control_names``, and the guidance
    ``guidance_trajectory`` (T, N, M).
    """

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
    diverged: bool = False
    effort_m: np.ndarray | None = field(default=None, repr=False)
    command_max: np.ndarray | None = field(default=None, repr=False)
    control_max_abs: np.ndarray | None = None
    tracking_error_m: np.ndarray | None = field(default=None, repr=False)
    state_names: tuple[str, ...] = ()
    control_names: tuple[str, ...] = ()
    state_trajectory: np.ndarray | None = field(default=None, repr=False)
    control_trajectory: np.ndarray | None = field(default=None, repr=False)
    guidance_trajectory: np.ndarray | None = field(default=None, repr=False)
    min_gap_m: np.ndarray | None = field(default=None, repr=False)
    enclosing_m: np.ndarray | None = field(default=None, repr=False)
    contact_events: tuple[tuple[int, int, int], ...] = ()
    gather_limit_m: float | None = None
    warnings: tuple[str, ...] = ()     # what makes the run meaningless (rdv.sim.checks)

    @property
    def Tc_time_s(self) -> float | None:
        return None if self.Tc_steps is None else self.Tc_steps * self.config.dt_s

    @property
    def time_s(self) -> np.ndarray:
        """Times of the per-step series (steps + 1,), seconds."""
        return np.arange(self.steps + 1) * self.config.dt_s

    def summary(self) -> dict:
        """The machine-readable summary (JSON-ready)."""
        travel = metrics.travel_stats(self.travelled_m, self.initial_m, self.final_m)
        c = self.config
        out = {
            "converged": self.converged,
            "stalled": self.stalled,
            "steps": self.steps,
            "time_s": self.steps * c.dt_s,
            "dt_s": c.dt_s,
            "Tc_steps": self.Tc_steps,
            "Tc_time": self.Tc_time_s,
            "n_agents": int(self.initial_m.shape[0]),
            "dim": int(self.initial_m.shape[1]),
            "eps": c.eps_m,
            "L": c.L,
            "gain": c.gain,
            "delta": c.delta_m,
            "integrator": c.integrator,
            "seed": c.seed,
            "dxm_initial": float(self.dxm_m[0]),
            "dxm_max": float(self.dxm_m.max()),
            "diameter_initial": float(self.diameter_m[0]),
            "diameter_final": float(self.diameter_m[-1]),
            "dL": travel.dL_m,
            "Delta": travel.Delta_m,
            "meeting_point": travel.meeting_point_m.tolist(),
            "centroid_initial": travel.centroid_initial_m.tolist(),
            "meeting_offset": travel.offset_m,
            # Dynamical agents (section IV-V).
            "dynamics": c.dynamics,
            "diverged": self.diverged,
            "diameter_max": float(self.diameter_m.max()),
            "hold_s": c.hold_time_s,
            "graph": _graph_label(c.graph),
            "delay_s": c.delay_steps * c.dt_s,
            "saturation": c.saturation,
            "drift": c.drift is not None,
            "leader_path": c.leader_path,
            "warnings": list(self.warnings),
        }
        out.update(c.kind.describe(c.kind_params()[1]))
        if self.effort_m is not None and self.effort_m.size:
            out["max_control_effort"] = float(self.effort_m.max())
            out["max_control_command"] = float(self.command_max.max())
            out["control_names"] = list(self.control_names)
            out["control_max_abs"] = [float(x) for x in self.control_max_abs]
        if self.min_gap_m is not None:
            out["radius_m"] = c.radius_m
            out["gap_m"] = c.gap_m
            out["keep_m"] = c.keep_m
            out["gather_radius_m"] = self.gather_limit_m
            out["enclosing_radius_final_m"] = float(self.enclosing_m[-1])
            out["min_gap_m"] = float(self.min_gap_m.min())
            out["contacts"] = len(self.contact_events)
            out["contact_events"] = [list(e) for e in self.contact_events]
        if self.tracking_error_m is not None:
            half = self.tracking_error_m[self.tracking_error_m.size // 2:]
            out["tracking_error_max_m"] = float(self.tracking_error_m.max())
            out["tracking_error_final_m"] = float(self.tracking_error_m[-1])
            out["tracking_error_late_max_m"] = float(half.max())
        return out


def _graph_label(graph: str | Path | Graph | None) -> str | None:
    if graph is None or isinstance(graph, str | Path):
        return None if graph is None else str(graph)
    return "custom"


# --------------------------------------------------------------------------- inputs


def load_array(path: Path, where: str) -> np.ndarray:
    """A 2-D float array from a .npy or .csv file; ConfigError naming ``where`` if not."""
    if not path.is_file():
        raise ConfigError(where, f"no such file: {path}")
    try:
        if path.suffix.lower() == ".npy":
            arr = np.load(path, allow_pickle=False)
        elif path.suffix.lower() == ".csv":
            with warnings.catch_warnings():     # an empty file: said below, in one line
                warnings.simplefilter("ignore")
                arr = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        else:
            raise ConfigError(where, f"{path}: unsupported file type {path.suffix!r} "
                              "(use .npy or .csv)")
    except ConfigError:
        raise
    except (ValueError, OSError, EOFError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(where, f"{path}: cannot read ({first})") from None
    if arr.ndim != 2:
        raise ConfigError(where, f"{path}: must have shape (N, M); got {arr.shape}")
    return arr


def load_positions(path: Path, dim: int | None = None) -> np.ndarray:
    """Start positions from a .npy or .csv file, shape (N, M); ConfigError if unusable."""
    where = "init"
    arr = load_array(path, where)
    if dim is not None and arr.shape[1] != dim:
        raise ConfigError(where, f"{path}: has M = {arr.shape[1]} columns but --dim is {dim}")
    if arr.shape[0] < 2 or arr.size == 0:
        held = "no positions" if arr.size == 0 else "1 position"
        raise ConfigError(where, f"{path}: holds {held}; a rendezvous needs at least 2 agents")
    try:
        return check_positions(arr, str(path))
    except ValueError as err:
        raise ConfigError(where, str(err)) from None


def load_graph(path: Path) -> Graph:
    """A fixed directed graph from a text file: one line per agent that hears anyone,
    ``i j [k ...]`` (whitespace or commas) meaning agent i follows agents j, k, ...
    (0-based). '#' starts a comment. Agents not listed hear nobody (Uc = 0)."""
    where = "graph"
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(where, f"{path}: cannot read ({err.strerror})") from None
    edges: dict[int, list[int]] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].replace(",", " ").split()
        if not line:
            continue
        try:
            ids = [int(tok) for tok in line]
        except ValueError:
            raise ConfigError(where, f"{path}:{lineno}: expected integers 'i j ...', "
                              f"got {raw.strip()!r}") from None
        if any(k < 0 for k in ids):
            raise ConfigError(where, f"{path}:{lineno}: agent indices must be ≥ 0")
        edges.setdefault(ids[0], []).extend(ids[1:])
    n = max([i for i in edges] + [j for js in edges.values() for j in js], default=-1) + 1
    return tuple(tuple(edges.get(i, ())) for i in range(n))


def resolve_graph(graph: str | Path | Graph | None, n: int) -> list[np.ndarray] | None:
    """Out-neighbour index arrays, one per agent, or None for the nearest-neighbour
    protocol. Validates against N agents (ConfigError on a bad graph)."""
    if graph is None:
        return None
    if isinstance(graph, str | Path):
        if str(graph) == "cycle":
            return [np.array([(i + 1) % n]) for i in range(n)]
        graph = load_graph(Path(graph))
    if len(graph) > n:
        raise ConfigError("graph", f"names agent {len(graph) - 1} but there are only {n}")
    out = []
    for i in range(n):
        nb = np.asarray(graph[i] if i < len(graph) else (), dtype=np.intp)
        if nb.size and (nb.min() < 0 or nb.max() >= n):
            raise ConfigError("graph", f"agent {i} follows an agent outside 0..{n - 1}")
        if (nb == i).any():
            raise ConfigError("graph", f"agent {i} follows itself")
        if np.unique(nb).size != nb.size:
            raise ConfigError("graph", f"agent {i} lists a neighbour twice")
        out.append(nb)
    return out


def initial_positions(config: SimConfig) -> np.ndarray:
    """The start poses' positions, or the init file's, or uniform random positions in
    [0, box]^M from default_rng(seed)."""
    dims = config.kind.dims
    if config.start is not None:
        return check_positions(np.array([p.position for p in config.start], dtype=np.float64),
                               "start")
    if config.init_path is not None:
        X = load_positions(Path(config.init_path), config.dim or
                           (dims[0] if len(dims) == 1 else None))
        if X.shape[1] not in dims:
            raise ConfigError("init", f"{config.init_path}: has M = {X.shape[1]} columns; "
                              f"{config.dynamics} needs M in {list(dims)}")
        return X
    rng = np.random.default_rng(config.seed)
    return rng.uniform(0.0, config.box_m, size=(config.n_agents,
                                                config.dim or config.default_dim))


def leader_state(config: SimConfig, start_m: np.ndarray, t_s: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Position (M,) m and velocity (M,) m/s of the driven leader at time t_s.

    linear: X0 + (v·t, 0, ...); sine: X0 + (v·t, A·sin(2πt/T), 0, ...).
    """
    m = start_m.shape[0]
    pos, vel = start_m.astype(np.float64).copy(), np.zeros(m)
    v = config.leader_speed_mps
    pos[0] += v * t_s
    vel[0] = v
    if config.leader_path == "sine" and m > 1:
        w = 2.0 * math.pi / config.leader_period_s
        pos[1] += config.leader_amplitude_m * math.sin(w * t_s)
        vel[1] = config.leader_amplitude_m * w * math.cos(w * t_s)
    return pos, vel


# --------------------------------------------------------------------------- bodies


class _Swarm:
    """Every agent's body, as rows of its kind's state (rdv.kinds), commanded by the
    kind's controller from each agent's own odometry and stepped by the kind's body: the
    functions, and the state layout, of the world and the agent processes.
    ``control(uc)`` returns (command, applied) (N, C)."""

    def __init__(self, config: SimConfig, states: np.ndarray,
                 field_uc: Callable[[np.ndarray], np.ndarray] | None) -> None:
        self.kind = config.kind
        assert self.kind.body is not None
        self.body = self.kind.body
        self.body_params, self.control_params = config.kind_params()
        self.states = states
        self.control_state: Any = None
        self.dt_s = config.dt_s
        self.field_uc = field_uc          # rk4 (single integrators): Uc re-evaluated inside
        m = self.positions().shape[1]
        self.state_names = self.body.state_layout(m).columns
        self.control_names = self.kind.command_layout(m).columns

    def odometry(self) -> OdomRows:
        if self._odometry_of is not self.states:
            self._odometry = self.body.odometry(self.states, self.body_params)
            self._odometry_of = self.states
        return self._odometry

    _odometry_of: np.ndarray | None = None

    def positions(self) -> np.ndarray:
        return self.odometry().positions

    def state(self) -> np.ndarray:
        return self.states.copy()

    def control(self, uc: np.ndarray, clearances: list | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        cmd, self.control_state = self.kind.steer(uc, self.odometry(), self.control_params,
                                                  self.control_state, self.dt_s, clearances)
        return cmd, self.body.actuated(cmd, self.body_params)

    def advance(self, command: np.ndarray, dt_s: float) -> None:
        if self.field_uc is not None:
            X = rk4_step(self.field_uc, self.positions(), dt_s, command)
            self.states = np.concatenate([X, command], axis=1)
        else:
            self.states = self.body.step(self.states, command, dt_s, self.body_params)

    def drive(self, i: int, pos: np.ndarray, vel: np.ndarray) -> None:
        assert self.body.lead is not None          # SimConfig rejects a leader otherwise
        row = self.body.lead(self.states[i], pos, vel, self.body_params)
        self.states = self.states.copy()
        self.states[i] = row


def _start_states(config: SimConfig, X: np.ndarray, initial_state: np.ndarray | None
                  ) -> np.ndarray:
    """The bodies' start rows: from the start poses, or from positions X (N, M) and the
    rest of the state (see :func:`run`)."""
    n, m = X.shape
    kind = config.kind
    if m not in kind.dims:
        raise ConfigError("dim", f"{config.dynamics} lives in M = {list(kind.dims)}; got "
                          f"M = {m}")
    body_params = config.kind_params()[0]
    if config.start is not None:
        return np.stack([kind.body.init(p, m, body_params) for p in config.start])
    rest = None
    if initial_state is not None and config.dynamics != "single_integrator":
        rest = np.asarray(initial_state, dtype=np.float64)
        if rest.shape[0] != n or not np.isfinite(rest).all():
            raise ConfigError("initial-state", f"must be finite with one row per agent "
                              f"({n}); got shape {rest.shape}")
        rest = rest.copy()
    try:
        return kind.body.start(X, rest, config.heading_rad, body_params)
    except (ValueError, IndexError) as err:
        raise ConfigError("initial-state", f"does not fit {config.dynamics}: {err}") from None


# --------------------------------------------------------------------------- guidance


def _heard_guidance(X: np.ndarray, heard: np.ndarray, nbrs: list[np.ndarray] | None,
                    eps: float, L: int, gain: float) -> np.ndarray:
    """Uc_i for every agent from what it hears: own position X[i], the others' positions
    as heard (``heard``, possibly delayed), restricted to the graph neighbours if any.

    Exactly the agent process's computation (rdv.math.guidance.guidance_and_neighbours on
    its neighbour table), one agent at a time. The fast path for a graph in which each
    agent follows exactly one other (the Fig. 19 cycle) evaluates the same expression,
    a·(X_j − X_i), for all rows at once; a unit test checks it is bit-identical.
    """
    n = X.shape[0]
    if nbrs is not None and all(nb.size == 1 for nb in nbrs):
        j = np.concatenate(nbrs)
        return gain * (heard[j] - X)
    uc = np.zeros_like(X)
    others = np.arange(n)
    for i in range(n):
        if nbrs is None:
            table = heard[others != i]
            Li = L
        else:
            table = heard[nbrs[i]]
            Li = max(1, nbrs[i].size)
        if table.shape[0]:
            uc[i] = guidance_and_neighbours(X[i], table, eps, Li, gain)[0]
    return uc


# --------------------------------------------------------------------------- run

_SMALL_N = 16


def _small_swarm_guidance(X: np.ndarray, eps: float, L: int, gain: float
                          ) -> tuple[np.ndarray, np.ndarray]:
    """swarm_guidance(X).uc and .distances[:, 0] for a handful of agents, by the one-agent
    form (rdv.math.guidance.guidance_and_neighbours on each agent's table of all others),
    which the guidance module guarantees equal bit for bit, and which is much cheaper
    than the whole-swarm form's set-up at this size. The first neighbour's distance is
    computed as the guidance module does (squares summed in dimension order, then sqrt).
    A unit test checks both against swarm_guidance."""
    n, m = X.shape
    uc = np.zeros_like(X)
    first = np.zeros(n, dtype=np.intp)
    idx = np.arange(n)
    for i in range(n):
        others = idx[idx != i]
        uc[i], order = guidance_and_neighbours(X[i], X[others], eps, L, gain)
        first[i] = others[order[0]]
    diff = X[first] - X
    sq = diff[:, 0] * diff[:, 0]
    for k in range(1, m):
        sq = sq + diff[:, k] * diff[:, k]
    return uc, np.sqrt(sq)


def _diameter(pos: np.ndarray) -> float:
    """metrics.diameter, with a shortcut for a handful of agents (the section V runs),
    where building a convex hull costs more than comparing every pair. The pair distance
    is computed by the same expression metrics uses, so the value is identical (a unit
    test checks this)."""
    if pos.shape[0] > _SMALL_N:
        return metrics.diameter(pos)
    if pos.shape[0] < 2:
        return 0.0
    diff = pos[:, None, :] - pos[None, :, :]
    return float(np.sqrt((diff * diff).sum(axis=-1)).max())


def run(config: SimConfig, initial_m: np.ndarray | None = None,
        on_step: Callable[[StepInfo], None] | None = None, *,
        initial_state: np.ndarray | None = None) -> SimResult:
    """Run the swarm until converged (diameter ≤ δ held for hold_s), stalled, diverged,
    or max_steps.

    initial_m (N, M) start positions (default: :func:`initial_positions`).
    initial_state: the rest of each body's start state — velocities (N, M) for double
    integrators, headings θ (N,) for cars, λ = (v, γ, ψ) (N, 3) for aircraft — default
    at rest / ``heading_rad`` / trimmed level flight at ``airspeed_mps`` (the kind's
    ``body.start``). With ``config.start`` the poses give the whole start state instead.
    """
    X = initial_positions(config) if initial_m is None else check_positions(initial_m)
    X = X.copy()
    n, m = X.shape
    if n < 2:
        raise ConfigError("initial", f"holds {n} position(s); a rendezvous needs at least 2 "
                          "agents")
    dt, eps, L, gain = config.dt_s, config.eps_m, config.L, config.gain
    nbrs = resolve_graph(config.graph, n)
    if config.drift is not None:
        drift = np.asarray(config.drift, dtype=np.float64)
        if drift.shape[1] != m or drift.shape[0] not in (1, n):
            raise ConfigError("drift", f"must have shape ({n}, {m}) or (1, {m}); got "
                              f"{drift.shape}")
    delay = config.delay_steps
    leader = n - 1 if config.leader_path is not None and n > 1 else None

    def field_uc(pos: np.ndarray) -> np.ndarray:   # rk4 only: no delay, no leader
        if nbrs is None:
            return swarm_guidance(pos, eps, L, gain).uc
        return _heard_guidance(pos, pos, nbrs, eps, L, gain)

    body = _Swarm(config, _start_states(config, X, initial_state),
                  field_uc if config.integrator == "rk4" else None)
    initial = body.positions().copy()
    history: deque[np.ndarray] = deque(maxlen=delay + 1)

    dxm_stride = max(1, round(config.dxm_every_s / dt))
    dxm_held = [0.0]

    def guide(pos: np.ndarray, k: int) -> tuple[np.ndarray, float, np.ndarray]:
        """Uc (N, M) from what each agent hears, d_xm of the true positions, and where
        each agent hears the others (N, M)."""
        history.append(pos.copy())
        heard = history[0] if len(history) > delay else initial
        if nbrs is None and delay == 0:
            if 1 < n <= _SMALL_N:
                uc, nearest = _small_swarm_guidance(pos, eps, L, gain)
                return uc, metrics.dxm_from_nearest(nearest, eps), pos
            sg = swarm_guidance(pos, eps, L, gain)
            return sg.uc, metrics.dxm_from_nearest(sg.distances[:, 0], eps), pos
        if n > 1 and k % dxm_stride == 0:
            dxm_held[0] = (metrics.dxm_from_nearest(_small_swarm_guidance(pos, eps, 1, 1.0)[1],
                                                    eps)
                           if n <= _SMALL_N else metrics.dxm(pos, eps))
        return _heard_guidance(pos, heard, nbrs, eps, L, gain), dxm_held[0], heard

    followers = np.ones(n, dtype=bool)
    if leader is not None:
        followers[leader] = False
    stall_steps = (math.ceil(config.stall_window_s / dt)
                   if config.stall_window_s > 0 and leader is None else 0)
    hold_steps = math.ceil(config.hold_time_s / dt - 1e-9)

    separation = config.separation
    sized = config.sized
    radii = config.radii(n)
    gather_limit = config.gather_limit_m(n) if sized else None
    gaps: list[float] = []
    enclosing: list[float] = []
    events: list[tuple[int, int, int]] = []
    touching: set[tuple[int, int]] = set()

    diam: list[float] = []
    dxm: list[float] = []
    effort: list[float] = []
    command_max: list[float] = []
    track: list[float] = []
    ctrl_abs = None
    travelled = np.zeros(n)
    rec_steps: list[int] = []
    rec_pos: list[np.ndarray] = []
    rec_state: list[np.ndarray] = []
    rec_ctrl: list[np.ndarray] = []
    rec_uc: list[np.ndarray] = []

    step = 0
    stalled = diverged = converged = False
    streak_start: int | None = None
    converged_at: int | None = None        # the step at which the criterion had held hold_s
    tc_step: int | None = None             # ... and the step it began to hold
    settle_steps = math.ceil(config.settle_s / dt - 1e-9)
    while True:
        pos = body.positions()
        uc, d_xm, heard = guide(pos, step)
        clearances = None
        if separation is not None and n > 1:
            clearances = swarm_clearances(pos, heard, separation)
            uc = np.stack([keep_separation(uc[i], clearances[i]) for i in range(n)])
        cmd, applied = body.control(uc, clearances)
        diam.append(_diameter(pos))
        met = diam[-1] <= config.delta_m
        if sized:
            con = metrics.contacts(pos, radii)
            gaps.append(con.min_gap_m if n > 1 else math.inf)
            now = set(con.pairs)
            events.extend((step, i, j) for i, j in sorted(now - touching))
            touching = now
            enclosing.append(metrics.enclosing_radius_m(pos)[1])
            met = enclosing[-1] <= gather_limit and not now
        dxm.append(d_xm if n > 1 else 0.0)
        a_f = np.abs(applied[followers])
        effort.append(float(a_f.max()) if a_f.size else 0.0)
        command_max.append(float(np.abs(cmd[followers]).max()) if a_f.size else 0.0)
        if a_f.size:
            top = a_f.max(axis=0)
            ctrl_abs = top if ctrl_abs is None else np.maximum(ctrl_abs, top)
        if leader is not None:
            gap = pos[followers] - pos[leader]
            track.append(float(np.sqrt((gap * gap).sum(axis=1)).max()))
        if step > 0 and on_step is not None:
            on_step(StepInfo(step, step * dt, diam[-1], dxm[-1]))

        if met:
            streak_start = step if streak_start is None else streak_start
        else:
            streak_start = None
        if converged_at is None and streak_start is not None and \
                step - streak_start >= hold_steps:
            converged_at, tc_step = step, streak_start
        converged = converged_at is not None
        if not math.isfinite(diam[-1]) or diam[-1] > config.diverge_factor * max(
                diam[0], config.delta_m):
            diverged = True
        if stall_steps and step >= stall_steps and not converged and not diverged:
            before = diam[-1 - stall_steps]
            if diam[-1] > before and diam[-1] > diam[0]:
                diverged = True         # not a stall: the swarm has spread out for a window
            else:
                stalled = before - diam[-1] <= 1e-9 * before
        settled = converged and step - converged_at >= settle_steps
        done = settled or diverged or stalled or step >= config.max_steps or n < 2
        if step == 0 or done or (config.record_every and step % config.record_every == 0):
            rec_steps.append(step)
            rec_pos.append(pos.copy())
            rec_state.append(body.state())
            rec_ctrl.append(applied.copy())
            rec_uc.append(uc.copy())
        if done:
            break

        body.advance(cmd, dt)
        step += 1
        if leader is not None:
            p_l, v_l = leader_state(config, initial[leader], step * dt)
            body.drive(leader, p_l, v_l)
        move = body.positions() - pos
        travelled += np.sqrt((move * move).sum(axis=1))

    diam_arr = np.asarray(diam)
    names = body.control_names
    tc = metrics.convergence_index(diam_arr, config.delta_m) if config.settle_s == 0.0 \
        else tc_step
    if sized:
        tc = tc_step
    result = SimResult(
        config=config,
        converged=bool(converged),
        stalled=bool(stalled),
        steps=step,
        Tc_steps=tc,
        diameter_m=diam_arr,
        dxm_m=np.asarray(dxm),
        travelled_m=travelled,
        initial_m=initial,
        final_m=body.positions().copy(),
        trajectory_steps=np.asarray(rec_steps),
        trajectory_m=np.stack(rec_pos),
        diverged=diverged,
        effort_m=np.asarray(effort),
        command_max=np.asarray(command_max),
        control_max_abs=(np.zeros(len(names)) if ctrl_abs is None else ctrl_abs),
        tracking_error_m=np.asarray(track) if leader is not None else None,
        state_names=tuple(body.state_names),
        control_names=tuple(names),
        state_trajectory=np.stack(rec_state),
        control_trajectory=np.stack(rec_ctrl),
        guidance_trajectory=np.stack(rec_uc),
        min_gap_m=np.asarray(gaps) if sized else None,
        enclosing_m=np.asarray(enclosing) if sized else None,
        contact_events=tuple(events),
        gather_limit_m=gather_limit,
    )
    result.warnings = checks.settings_warnings(config, n) + checks.outcome_warnings(result)
    return result
