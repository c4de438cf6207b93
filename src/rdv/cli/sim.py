"""``rdv sim``: the shell around :func:`rdv.sim.core.run` (parse, build config, run, report)."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from rdv.comms.config import ConfigError
from rdv.sim.core import (
    DYNAMICS,
    LEADER_PATHS,
    SimConfig,
    SimResult,
    initial_positions,
    load_array,
    resolve_graph,
    run,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = SimConfig()
    p.add_argument("--agents", type=int, default=d.n_agents, metavar="N", help="number of agents")
    p.add_argument("--dim", type=int, default=None, metavar="M",
                   help="dimension of the space (default 2, or the --init file's M)")
    p.add_argument("--box", type=float, default=d.box_m, metavar="SIZE",
                   help="side of the start box [0, SIZE]^M, metres")
    p.add_argument("--eps", type=float, default=d.eps_m, metavar="E",
                   help="ε, radius of the priority zone, metres (0: conventional protocol)")
    p.add_argument("--L", type=int, default=d.L, help="number of priority neighbours")
    p.add_argument("--gain", type=float, default=d.gain, metavar="A", help="gain a_ij, 1/s")
    p.add_argument("--dt", type=float, default=d.dt_s, metavar="DT", help="time step, s")
    p.add_argument("--delta", type=float, default=d.delta_m, metavar="D",
                   help="δ: converged when the swarm diameter is ≤ D metres")
    p.add_argument("--max-steps", type=int, default=d.max_steps, metavar="K")
    p.add_argument("--seed", type=int, default=d.seed, metavar="S")
    p.add_argument("--init", type=Path, default=None, metavar="FILE",
                   help="start positions, .npy or .csv of shape N×M (overrides --agents)")
    p.add_argument("--integrator", choices=["euler", "rk4"], default=d.integrator)
    p.add_argument("--stall-window", type=float, default=d.stall_window_s, metavar="S",
                   help="stop, not converged, when the diameter stops shrinking for S seconds "
                        "of sim time (0: never)")
    p.add_argument("--json", default=None, metavar="PATH|-",
                   help="write the summary as JSON to PATH, or to stdout with '-'")
    p.add_argument("--save-trajectory", type=Path, default=None, metavar="FILE.npz")
    p.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="write a Rerun recording of the run (open it with `rerun FILE.rrd`)")
    p.add_argument("--record-every", type=int, default=None, metavar="K",
                   help="keep every K-th step in the saved trajectory or recording (default: "
                        "~500 frames for --save-trajectory, every step for --rrd)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    g = p.add_argument_group("dynamical agents (paper sections IV-V)")
    g.add_argument("--dynamics", choices=list(DYNAMICS), default=d.dynamics,
                   help="body: single (Ẋ = Uc), double (Ẍ = U, eqs. 34-36), car (eqs. 47-50) "
                        "or pointmass_aircraft (eqs. 57-64)")
    g.add_argument("--b", type=float, default=d.b, help="double: damping b, 1/s")
    g.add_argument("--Kd", type=float, default=d.Kd,
                   help="double: NADF coefficient K_d, 1/s (0: plain damping, eq. 34)")
    g.add_argument("--K1", type=float, default=d.K1, help="car: speed gain, vc = K1·|Uc|")
    g.add_argument("--K2", type=float, default=d.K2,
                   help="car: heading gain, turn rate K2·wrap(arg Uc − θ), 1/s")
    g.add_argument("--saturation", type=float, default=None, metavar="U_MAX",
                   help="single/double: clip every control component to ±U_MAX")
    g.add_argument("--drift", type=Path, default=None, metavar="FILE",
                   help="single/double: external drift, .npy/.csv rows (N×M, or one row for "
                        "all): a velocity (single) or a force per unit mass (double)")
    g.add_argument("--delay", type=float, default=d.delay_s, metavar="S",
                   help="agents hear the others' positions S seconds old")
    g.add_argument("--graph", default=None, metavar="cycle|FILE",
                   help="fixed directed graph instead of the nearest-neighbour protocol: "
                        "'cycle' (i follows i+1 mod N, Fig. 19) or a file of lines 'i j ...'")
    g.add_argument("--leader-path", choices=list(LEADER_PATHS), default=None,
                   help="drive the last agent along a line or a sine; the others track it")
    g.add_argument("--leader-speed", type=float, default=d.leader_speed_mps, metavar="V",
                   help="leader speed along x, m/s")
    g.add_argument("--leader-amplitude", type=float, default=d.leader_amplitude_m,
                   metavar="A", help="sine leader: amplitude along y, m")
    g.add_argument("--leader-period", type=float, default=d.leader_period_s, metavar="T",
                   help="sine leader: period, s")
    g.add_argument("--hold", type=float, default=None, metavar="S",
                   help="converged once the diameter has stayed ≤ δ for S seconds "
                        "(default 0 for single integrators, 2 otherwise)")
    g.add_argument("--heading", type=float, default=d.heading_rad, metavar="RAD",
                   help="car/aircraft: initial heading, rad")
    g.add_argument("--airspeed", type=float, default=d.airspeed_mps, metavar="V",
                   help="aircraft: initial airspeed, m/s")


def config_from_args(args: argparse.Namespace) -> SimConfig:
    record = args.record_every
    if record is None:
        record = (1 if args.rrd else max(1, args.max_steps // 500) if args.save_trajectory
                  else 0)
    with _flag_errors():
        drift = None
        if args.drift is not None:
            drift = tuple(tuple(float(x) for x in row)
                          for row in load_array(args.drift, "drift"))
        return SimConfig(n_agents=args.agents, dim=args.dim, box_m=args.box, eps_m=args.eps,
                         L=args.L, gain=args.gain, dt_s=args.dt, delta_m=args.delta,
                         max_steps=args.max_steps, seed=args.seed, init_path=args.init,
                         integrator=args.integrator, stall_window_s=args.stall_window,
                         record_every=record, dynamics=args.dynamics, b=args.b, Kd=args.Kd,
                         K1=args.K1, K2=args.K2, saturation=args.saturation, drift=drift,
                         delay_s=args.delay, graph=args.graph, leader_path=args.leader_path,
                         leader_speed_mps=args.leader_speed,
                         leader_amplitude_m=args.leader_amplitude,
                         leader_period_s=args.leader_period, hold_s=args.hold,
                         heading_rad=args.heading, airspeed_mps=args.airspeed)


@contextlib.contextmanager
def _flag_errors() -> Iterator[None]:
    """Report a config field by the command-line flag that sets it (``--eps``)."""
    try:
        yield
    except ConfigError as err:
        raise ConfigError(f"--{err.field}", str(err).split(": ", 1)[1]) from None


def main(args: argparse.Namespace) -> int:
    if args.rrd is not None and args.rrd.suffix != ".rrd":
        raise ConfigError("--rrd", f"the recording file must end in .rrd, got {args.rrd}")
    config = config_from_args(args)
    with _flag_errors():
        initial = initial_positions(config)  # validates --init before anything runs
        resolve_graph(config.graph, initial.shape[0])  # and --graph
    bar = None
    on_step = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=config.max_steps, desc="rdv sim", unit="step", file=sys.stderr,
                   disable=None, mininterval=0.5, leave=False)

        def on_step(info) -> None:
            bar.update(1)
            if info.step % 50 == 0:
                bar.set_postfix(diameter=f"{info.diameter_m:.3g}", dxm=f"{info.dxm_m:.3g}")

    try:
        result = run(config, initial, on_step=on_step)
    finally:
        if bar is not None:
            bar.close()
    summary = result.summary()
    if args.save_trajectory:
        save_trajectory(result, args.save_trajectory)
    if args.rrd is not None:
        from rdv.monitor.rerun_log import save_sim_rrd  # the one module that imports rerun

        t0 = time.perf_counter()
        save_sim_rrd(result, args.rrd)
        print(f"recording: {args.rrd} ({time.perf_counter() - t0:.1f} s to write; open it "
              f"with: rerun {args.rrd})", file=sys.stderr)
    # With --json - the JSON alone goes to stdout and the human summary to stderr.
    print(human_summary(summary), file=sys.stderr if args.json == "-" else sys.stdout)
    if args.json == "-":
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2) + "\n")
    return 0


def human_summary(s: dict) -> str:
    outcome = ("converged" if s["converged"] else
               "diverged" if s.get("diverged") else
               "stalled (not converged)" if s["stalled"] else "not converged (max steps)")
    lines = [
        f"{s['n_agents']} agents in {s['dim']}-D, ε = {s['eps']:g} m, L = {s['L']}, "
        f"a = {s['gain']:g}, dt = {s['dt_s']:g} s, {s['integrator']}: {outcome}",
        f"  steps {s['steps']}  Tc = {s['Tc_steps']} steps"
        + (f" ({s['Tc_time']:.3g} s)" if s["Tc_time"] is not None else ""),
        f"  d_xm initial {s['dxm_initial']:.3g} m, max {s['dxm_max']:.3g} m;  diameter "
        f"{s['diameter_initial']:.3g} → {s['diameter_final']:.3g} m (δ = {s['delta']:g})",
        f"  dL {s['dL']:.3g} m, Δ {s['Delta']:.3g} m;  meeting point "
        f"{np.round(s['meeting_point'], 3).tolist()}, {s['meeting_offset']:.3g} m from "
        f"the initial centroid",
    ]
    dyn = s.get("dynamics", "single")
    if dyn != "single" or s.get("graph") or s.get("delay_s") or s.get("leader_path"):
        extra = {"double": f"b = {s.get('b')}, Kd = {s.get('Kd')}",
                 "car": f"K1 = {s.get('K1')}, K2 = {s.get('K2')}"}.get(dyn, "")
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
    return "\n".join(lines)


def save_trajectory(result: SimResult, path: Path) -> None:
    extra = {}
    if result.state_trajectory is not None:
        extra = dict(states=result.state_trajectory, state_names=np.array(result.state_names),
                     controls=result.control_trajectory,
                     control_names=np.array(result.control_names),
                     guidance=result.guidance_trajectory, effort=result.effort_m)
    np.savez_compressed(path, steps=result.trajectory_steps, positions_m=result.trajectory_m,
                        dt_s=result.config.dt_s, diameter_m=result.diameter_m,
                        dxm_m=result.dxm_m, travelled_m=result.travelled_m,
                        summary_json=json.dumps(result.summary()), **extra)
