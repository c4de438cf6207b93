"""``rdv sim``: the shell around :func:`rdv.api.simulate` and :func:`rdv.api.simulate_scenario`
(parse, check where the results go, build the config, run, report)."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rdv import api
from rdv.comms.config import ConfigError, SettingsWarning
from rdv.comms.output import check_output_path, viewer_command, write_json
from rdv.scenario import Scenario, load_scenario
from rdv.scenario.loader import MAX_L
from rdv.sim.checks import check_memory, settings_warnings
from rdv.sim.core import (
    DYNAMICS,
    LEADER_PATHS,
    SimConfig,
    initial_positions,
    load_array,
    resolve_graph,
)
from rdv.sim.scenario import config_from_scenario
from rdv.sim.trajectory import save_trajectory

# Each flag sets the SimConfig field it names; only the flags given reach the config (their
# defaults are SimConfig's). The first ones are what a scenario decides (rdv sim --scenario).
_FIELDS = {"agents": "n_agents", "dim": "dim", "box": "box_m", "eps": "eps_m", "L": "L",
           "gain": "gain", "dt": "dt_s", "delta": "delta_m", "seed": "seed", "init": "init_path",
           "dynamics": "dynamics", "b": "b", "Kd": "Kd", "K1": "K1", "K2": "K2",
           "saturation": "saturation", "drift": "drift", "hold": "hold_s",
           "heading": "heading_rad", "airspeed": "airspeed_mps",
           "max_steps": "max_steps", "integrator": "integrator", "stall_window": "stall_window_s",
           "delay": "delay_s", "graph": "graph", "leader_path": "leader_path",
           "leader_speed": "leader_speed_mps", "leader_amplitude": "leader_amplitude_m",
           "leader_period": "leader_period_s"}
_SCENARIO_FLAGS = tuple(_FIELDS)[:list(_FIELDS).index("max_steps")]


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = SimConfig()
    p.argument_default = argparse.SUPPRESS           # a flag not given sets nothing
    p.add_argument("--scenario", default=None, metavar="FILE|NAME",
                   help="take the agents, their kind, ε, L, gain, control and body "
                        "parameters, start poses, dt and convergence from a scenario (as "
                        "rdv up does); says what of it the simulator leaves out")
    p.add_argument("--agents", type=int, metavar="N",
                   help=f"number of agents (default {d.n_agents})")
    p.add_argument("--dim", type=int, metavar="M",
                   help="dimension of the space (default 2, or the --init file's M)")
    p.add_argument("--box", type=float, metavar="SIZE",
                   help=f"side of the start box [0, SIZE]^M, metres (default {d.box_m:g})")
    p.add_argument("--eps", type=float, metavar="E",
                   help=f"ε, radius of the priority zone, metres (0: conventional protocol; "
                        f"default {d.eps_m:g})")
    p.add_argument("--L", type=int, help=f"number of priority neighbours (default {d.L})")
    p.add_argument("--gain", type=float, metavar="A",
                   help=f"gain a_ij, 1/s (default {d.gain:g})")
    p.add_argument("--dt", type=float, metavar="DT", help=f"time step, s (default {d.dt_s:g})")
    p.add_argument("--delta", type=float, metavar="D",
                   help=f"δ: converged when the swarm diameter is ≤ D metres "
                        f"(default {d.delta_m:g})")
    p.add_argument("--max-steps", type=int, metavar="K",
                   help=f"give up after K steps (default {d.max_steps}, or the scenario's "
                        "timeout)")
    p.add_argument("--seed", type=int, metavar="S", help=f"default {d.seed}")
    p.add_argument("--init", type=Path, metavar="FILE",
                   help="start positions, .npy or .csv of shape N×M (overrides --agents)")
    p.add_argument("--integrator", choices=["euler", "rk4"],
                   help=f"default {d.integrator}")
    p.add_argument("--stall-window", type=float, metavar="S",
                   help="stop, not converged, when the diameter stops shrinking for S seconds "
                        f"of sim time (0: never; default {d.stall_window_s:g})")
    p.add_argument("--json", default=None, metavar="PATH|-",
                   help="write the summary as JSON to PATH, or to stdout with '-'")
    p.add_argument("--save-trajectory", type=Path, default=None, metavar="FILE.npz")
    p.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="write a Rerun recording of the run (the command that opens it is "
                        "printed)")
    p.add_argument("--record-every", type=int, default=None, metavar="K",
                   help="keep every K-th step in the saved trajectory or recording (default: "
                        "~500 frames for --save-trajectory, every step for --rrd)")
    p.add_argument("--no-progress", action="store_true", default=False,
                   help="no progress bar on stderr")
    g = p.add_argument_group("dynamical agents (paper sections IV-V)")
    g.add_argument("--dynamics", metavar="KIND",
                   help=f"the agents' kind: {', '.join(DYNAMICS)} (default {d.dynamics}; "
                        "Ẋ = Uc, Ẍ = U with eqs. 34-36, eqs. 47-50, eqs. 57-64)")
    g.add_argument("--b", type=float,
                   help=f"double_integrator: damping b, 1/s (default {d.b:g})")
    g.add_argument("--Kd", type=float,
                   help="double_integrator: NADF coefficient K_d, 1/s (0: plain damping, "
                        "eq. 34; the default)")
    g.add_argument("--K1", type=float, help=f"car: speed gain, vc = K1·|Uc| (default {d.K1:g})")
    g.add_argument("--K2", type=float,
                   help=f"car: heading gain, turn rate K2·wrap(arg Uc − θ), 1/s "
                        f"(default {d.K2:g})")
    g.add_argument("--saturation", type=float, metavar="U_MAX",
                   help="single/double_integrator: clip every control component to ±U_MAX")
    g.add_argument("--drift", type=Path, metavar="FILE",
                   help="single/double_integrator: external drift, .npy/.csv rows (N×M, or "
                        "one row for all): a velocity (single) or a force per unit mass "
                        "(double)")
    g.add_argument("--delay", type=float, metavar="S",
                   help="agents hear the others' positions S seconds old")
    g.add_argument("--graph", metavar="cycle|FILE",
                   help="fixed directed graph instead of the nearest-neighbour protocol: "
                        "'cycle' (i follows i+1 mod N, Fig. 19) or a file of lines 'i j ...'")
    g.add_argument("--leader-path", choices=list(LEADER_PATHS),
                   help="drive the last agent along a line or a sine; the others track it")
    g.add_argument("--leader-speed", type=float, metavar="V",
                   help=f"leader speed along x, m/s (default {d.leader_speed_mps:g})")
    g.add_argument("--leader-amplitude", type=float, metavar="A",
                   help=f"sine leader: amplitude along y, m (default {d.leader_amplitude_m:g})")
    g.add_argument("--leader-period", type=float, metavar="T",
                   help=f"sine leader: period, s (default {d.leader_period_s:g})")
    g.add_argument("--hold", type=float, metavar="S",
                   help="converged once the diameter has stayed ≤ δ for S seconds "
                        "(default 0 for single integrators, 2 otherwise)")
    g.add_argument("--heading", type=float, metavar="RAD",
                   help="car/pointmass_aircraft: initial heading, rad (default 0)")
    g.add_argument("--airspeed", type=float, metavar="V",
                   help=f"pointmass_aircraft: initial airspeed, m/s (default "
                        f"{d.airspeed_mps:g})")


def config_from_args(args: argparse.Namespace) -> SimConfig:
    return _config_and_scenario(args)[0]


def _config_and_scenario(args: argparse.Namespace
                         ) -> tuple[SimConfig, Scenario | None, dict[str, Any]]:
    """The run's config, and with --scenario the scenario and the SimConfig fields the
    flags give on top of it."""
    given = {_FIELDS[f]: value for f, value in vars(args).items() if f in _FIELDS}
    scn = None
    if args.scenario is not None:
        clash = [flag for flag in _SCENARIO_FLAGS if _FIELDS[flag] in given]
        if clash:
            raise ConfigError(f"--{clash[0]}".replace("_", "-"), "the scenario sets it "
                              "(--scenario): leave the flag out, or change the scenario")
        scn = load_scenario(args.scenario)
        config = config_from_scenario(scn, **given)[0]
    else:
        with _flag_errors():
            if "drift" in given:
                given["drift"] = tuple(tuple(float(x) for x in row)
                                       for row in load_array(given["drift"], "drift"))
            config = SimConfig(**given)
    record = args.record_every
    if record is None:
        record = (1 if args.rrd else max(1, config.max_steps // 500) if args.save_trajectory
                  else 0)
    given["record_every"] = record
    if config.L > MAX_L:
        raise ConfigError("--L", f"must be ≤ {MAX_L:,} (as in a scenario), got {config.L}")
    with _flag_errors():
        return replace(config, record_every=record), scn, given


@contextlib.contextmanager
def _flag_errors() -> Iterator[None]:
    """Report a config field by the command-line flag that sets it (``--eps``)."""
    try:
        yield
    except ConfigError as err:
        raise ConfigError(f"--{err.field}", str(err).split(": ", 1)[1]) from None


def main(args: argparse.Namespace) -> int:
    # Where the results go is checked first: a run never ends in an error about them.
    json_path = (check_output_path(args.json, "--json", stdout_ok=True)
                 if args.json is not None else None)
    if args.rrd is not None:
        check_output_path(args.rrd, "--rrd", suffix=".rrd")
    if args.save_trajectory is not None:
        check_output_path(args.save_trajectory, "--save-trajectory", suffix=".npz")
    config, scenario, given = _config_and_scenario(args)
    with _flag_errors():
        if config.init_path is None and scenario is None:   # before drawing N positions
            check_memory(config, config.n_agents, config.dim or 2, "agents")
        initial = initial_positions(config)  # validates --init before anything runs
        resolve_graph(config.graph, initial.shape[0])  # and --graph
        check_memory(config, initial.shape[0], initial.shape[1],
                     "init" if config.init_path is not None else "agents")
    progress = not (args.no_progress or args.quiet)
    # The settings' warnings now, on stderr; every warning (these, what a scenario loses in
    # the simulator, the outcome's) then ends the summary, so the API's are not repeated.
    for text in settings_warnings(config, initial.shape[0]):
        warnings.warn(text, SettingsWarning, stacklevel=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettingsWarning)
        if scenario is not None:
            result = api.simulate_scenario(scenario, progress=progress, **given)
        else:
            result = api.simulate(config, initial_m=initial, progress=progress)
    summary = result.summary()
    if args.save_trajectory:
        save_trajectory(result, args.save_trajectory)
    if args.rrd is not None:
        t0 = time.perf_counter()
        api.save_recording(result, args.rrd)
        print(f"recording: {args.rrd} ({time.perf_counter() - t0:.1f} s to write; open it "
              f"with: {viewer_command(args.rrd)})", file=sys.stderr)
    # With --json - the JSON alone goes to stdout and the human summary to stderr.
    to_stdout = args.json is not None and json_path is None
    print(human_summary(summary), file=sys.stderr if to_stdout else sys.stdout)
    if args.json is not None:
        write_json(summary, args.json)
    return 0


def human_summary(s: dict) -> str:
    outcome = ("converged" if s["converged"] else
               "diverged" if s.get("diverged") else
               "stalled (not converged)" if s["stalled"] else "not converged (max steps)")
    lines = [
        f"{s['n_agents']} agents in {s['dim']}-D, ε = {s['eps']:g} m, L = {s['L']}, "
        f"a = {s['gain']:g}, dt = {s['dt_s']:g} s, {s['integrator']}: {outcome}",
        f"  steps {s['steps']}  "
        + (f"Tc = {s['Tc_steps']} steps ({s['Tc_time']:.3g} s)" if s["Tc_steps"] is not None
           else "Tc: none (the diameter never stayed ≤ δ)"),
        f"  d_xm initial {s['dxm_initial']:.3g} m, max {s['dxm_max']:.3g} m;  diameter "
        f"{s['diameter_initial']:.3g} → {s['diameter_final']:.3g} m (δ = {s['delta']:g})",
        f"  dL {s['dL']:.3g} m, Δ {s['Delta']:.3g} m;  meeting point "
        f"{np.round(s['meeting_point'], 3).tolist()}, {s['meeting_offset']:.3g} m from "
        f"the initial centroid",
    ]
    dyn = s.get("dynamics", "single_integrator")
    if dyn != "single_integrator" or s.get("graph") or s.get("delay_s") or s.get("leader_path"):
        extra = ", ".join(f"{k} = {s[k]}" for k in ("b", "Kd", "K1", "K2") if k in s)
        extra = f" {extra}" if extra else ""
        lines.append(f"  dynamics {dyn}{extra}; graph {s.get('graph') or 'nearest-neighbour'}"
                     f"; delay {s.get('delay_s', 0):g} s; saturation {s.get('saturation')}; "
                     f"drift {'yes' if s.get('drift') else 'no'}")
        lines.append(f"  largest inter-agent distance over time {s['diameter_max']:.3g} m; "
                     f"largest control effort {s.get('max_control_effort', 0):.3g} "
                     f"({', '.join(s.get('control_names', []))})")
        if "tracking_error_final_m" in s:
            lines.append(f"  leader ({s['leader_path']}): largest follower distance "
                         f"{s['tracking_error_max_m']:.3g} m, late "
                         f"{s['tracking_error_late_max_m']:.3g} m, final "
                         f"{s['tracking_error_final_m']:.3g} m")
    lines += [f"  warning: {text}" for text in s.get("warnings", ())]
    return "\n".join(lines)

