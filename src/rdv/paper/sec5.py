"""Section V of the paper, dynamical agents: Figs. 20-43, re-run and measured.

Each experiment is ``run(out_dir, quick, progress) -> Section``: it runs the whole-swarm
simulator (:func:`rdv.sim.core.run`, i.e. the same guidance, control and body functions as
the agent and world processes), draws its figures into ``out_dir`` (matplotlib, Agg) and
returns a markdown section with a table of measured outcomes next to what the paper
says. Nothing here is tuned toward the paper's pictures: the parameters the paper gives
are used as given, the ones it does not give are chosen once and stated.

Choices the paper leaves open (stated in every section's text):

* five agents at fixed start positions spread over a 20 m square (the paper gives no
  coordinates; with unit gain this puts the first control forces at ~14 m/s², the scale
  of the paper's "fx = 15.5, fy = 12.5");
* guidance gain a = 1 1/s, convergence δ = 0.1 m held for 2 s;
* control period = integration step dt = 5 ms; NADF with K_d = 150 needs
  dt·(b + K_d) < 1 for a non-oscillating sampled damping (at 10 ms the sampled NADF
  over-corrects and Tc of some runs changes several-fold, so ``quick`` keeps 5 ms and
  only shortens the horizons: aircraft and tracking runs are shorter, and a run that
  has not converged by then says so);
* for the car, r = 5 cm, Ln = 25 cm; for the aircraft, m = 10 kg, 15-35 m/s, bank ±45°.

``EXPERIMENTS`` maps a key to an :class:`Experiment`. Until ``rdv/paper/report.py`` (the report
driver) defines the shared Section type, :class:`Section` here carries the markdown and
the PNG paths; ``python -m rdv.paper.sec5 --out DIR [--quick]`` writes a stand-alone
report of this section.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.spatial import cKDTree

from rdv.math.dynamics import CarParams
from rdv.sim.core import SimConfig, SimResult
from rdv.sim.core import run as _sim_run

__all__ = ["EXPERIMENTS", "Experiment", "Section", "main"]

Progress = Callable[[str], None] | None

# Five agents (metres). Drawn once from default_rng(3) in [0, 20]² and written out, so the
# experiments do not depend on the generator's stream.
START_5 = np.array([[1.72, 4.16], [15.23, 3.32], [17.20, 13.86], [8.89, 17.74], [2.14, 9.78]])
DRIFT = ((0.0, 1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, 0.0), (0.0, -1.0))   # paper, fd_i


@dataclass(frozen=True)
class Section:
    """One section of the report: a title, its markdown body and the figures it made."""

    key: str
    title: str
    markdown: str
    figures: list[Path] = field(default_factory=list)

    def as_tuple(self) -> tuple[str, list[Path]]:
        return self.markdown, list(self.figures)


@dataclass(frozen=True)
class Experiment:
    key: str
    title: str
    figures: str                   # the paper's figure numbers
    run: Callable[[Path, bool, Progress], Section]


# --------------------------------------------------------------------------- helpers

_CACHE: dict[tuple, SimResult] = {}


def run(config: SimConfig, start: np.ndarray, **kw) -> SimResult:
    """rdv.sim.core.run, memoised within the process: several figures share Fig. 22's run."""
    key = (config, np.asarray(start).tobytes(), repr(sorted(kw.items())))
    if key not in _CACHE:
        from rdv.paper.report import record_run

        _CACHE[key] = _sim_run(config, start, **kw)
        record_run(_CACHE[key], f"sec5-{config.dynamics}")
    return _CACHE[key]



def _say(progress: Progress, msg: str) -> None:
    if progress is not None:
        progress(msg)


def _dt(quick: bool) -> float:
    return 0.005                   # the same in both modes: see the module docstring


def _base(quick: bool, **kw) -> SimConfig:
    dt = _dt(quick)
    t_max = kw.pop("t_max_s", 150.0 if quick else 300.0)
    cfg = dict(dynamics="double_integrator", graph="cycle", b=2.0, Kd=150.0, gain=1.0, eps_m=1.0,
               L=1, dt_s=dt, delta_m=0.1, hold_s=2.0, max_steps=round(t_max / dt),
               stall_window_s=30.0, record_every=max(1, round(0.05 / dt)), dxm_every_s=0.5)
    cfg.update(kw)
    return SimConfig(**cfg)


def _fmt(x: float | None, nd: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{nd}g}"


def _outcome(r: SimResult) -> str:
    if r.converged:
        return "yes"
    if r.diverged:
        return "no (diverged)"
    if r.stalled:
        return "no (stalled)"
    return f"no (within {r.steps * r.config.dt_s:.0f} s)"


def _row(label: str, r: SimResult, paper: str, extra: list[str] | None = None) -> str:
    s = r.summary()
    cells = [label, _outcome(r), _fmt(r.Tc_time_s), _fmt(s.get("max_control_effort")),
             _fmt(s["diameter_max"]), _fmt(s["diameter_final"])]
    cells += extra or []
    cells.append(paper)
    return "| " + " | ".join(cells) + " |"


def _table(rows: list[str], extra_cols: list[str] | None = None) -> str:
    head = ["run", "converged", "Tc (s)", "largest control effort",
            "largest inter-agent distance (m)", "final diameter (m)"]
    head += extra_cols or []
    head.append("paper")
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *rows])


def _path_deviation(r: SimResult, ref: SimResult) -> float:
    """Largest distance of any point of r's paths from the same agent's path in ref, m."""
    worst = 0.0
    for i in range(r.trajectory_m.shape[1]):
        tree = cKDTree(_densify(ref.trajectory_m[:, i]))
        d, _ = tree.query(r.trajectory_m[:, i])
        worst = max(worst, float(d.max()))
    return worst


def _densify(path: np.ndarray, step_m: float = 0.01) -> np.ndarray:
    seg = np.diff(path, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / step_m).astype(int))
    pts = [path[:1]]
    for k in range(seg.shape[0]):
        t = (np.arange(1, n[k] + 1) / n[k])[:, None]
        pts.append(path[k] + t * seg[k])
    return np.concatenate(pts)


def _traj(ax, r: SimResult, title: str, ref: SimResult | None = None) -> None:
    P = r.trajectory_m
    for i in range(P.shape[1]):
        if ref is not None:
            ax.plot(ref.trajectory_m[:, i, 0], ref.trajectory_m[:, i, 1], color="0.75",
                    lw=2.5, zorder=1)
        line, = ax.plot(P[:, i, 0], P[:, i, 1], lw=1.0, zorder=2, label=f"agent {i + 1}")
        ax.plot(P[0, i, 0], P[0, i, 1], "o", color=line.get_color(), zorder=3)
        ax.plot(P[-1, i, 0], P[-1, i, 1], "x", color="k", zorder=3)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def _diam(ax, runs: list[tuple[str, SimResult]], title: str) -> None:
    for label, r in runs:
        ax.semilogy(r.time_s, np.maximum(r.diameter_m, 1e-6), label=label)
    ax.axhline(runs[0][1].config.delta_m, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("largest inter-agent distance (m)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)


def _controls(ax, r: SimResult, agent: int, title: str) -> None:
    t = r.trajectory_steps * r.config.dt_s
    for c, name in enumerate(r.control_names):
        ax.plot(t, r.control_trajectory[:, agent, c], lw=0.8, label=name)
    ax.set_xlabel("t (s)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def _save(fig, out_dir: Path, name: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / name
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _setup_text(cfg: SimConfig) -> str:
    return (f"Setup: five agents at fixed starts in a 20 m square, gain a = {cfg.gain:g} 1/s, "
            f"dt = control period = {cfg.dt_s * 1e3:g} ms, δ = {cfg.delta_m:g} m held for "
            f"{cfg.hold_time_s:g} s, at most {cfg.max_steps * cfg.dt_s:.0f} s.")


# --------------------------------------------------------------------------- Figs. 20-24


def fig20_24(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    base = _base(quick)
    _say(progress, "figs 20-24: single, plain damping, NADF, Kd = 0")
    si = run(replace(base, dynamics="single_integrator", hold_s=0.0), START_5)
    small_b = run(replace(base, b=0.5, Kd=0.0, stall_window_s=0.0), START_5)
    nadf = run(replace(base, b=2.0, Kd=150.0), START_5)
    kd0 = run(replace(base, b=2.0, Kd=0.0), START_5)
    nadf_small_b = run(replace(base, b=0.5, Kd=150.0), START_5)

    fig, axes = plt.subplots(2, 2, figsize=(9, 8.5))
    _traj(axes[0, 0], si, "Fig. 20: single integrators, Fig. 19 graph")
    _traj(axes[0, 1], small_b, "Fig. 21: double integrators, plain damping b = 0.5")
    _traj(axes[1, 0], nadf, "Fig. 22: NADF, Kd = 150, b = 2 (grey: single integr.)", ref=si)
    _traj(axes[1, 1], kd0, "Fig. 24: Kd = 0, b = 2 (grey: single integrators)", ref=si)
    f1 = _save(fig, out_dir, "fig20_24_trajectories.png")

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    _controls(axes[0], nadf, 0, "Fig. 23: control signal of agent 1, NADF (m/s²)")
    _diam(axes[1], [("single", si), ("plain b = 0.5", small_b), ("NADF b = 2", nadf),
                    ("Kd = 0, b = 2", kd0), ("NADF b = 0.5", nadf_small_b)],
          "largest inter-agent distance")
    axes[1].set_ylim(1e-2, 1e3)
    f2 = _save(fig, out_dir, "fig23_controls_and_distance.png")

    dev = {k: _path_deviation(r, si) for k, r in (("nadf", nadf), ("kd0", kd0),
                                                  ("nadf_small_b", nadf_small_b))}
    rows = [
        _row("single integrators (Fig. 20)", si, "converges", ["—"]),
        _row("double, plain damping b = 0.5 (Fig. 21)", small_b, "fails to converge",
             ["—"]),
        _row("double, NADF Kd = 150, b = 2 (Fig. 22-23)", nadf,
             "converges; paths almost those of Fig. 20; convergence rate unaffected",
             [_fmt(dev["nadf"])]),
        _row("double, Kd = 0, b = 2 (Fig. 24)", kd0, "converges with large transients",
             [_fmt(dev["kd0"])]),
        _row("double, NADF Kd = 150, b = 0.5 (not in paper)", nadf_small_b,
             "Prop. 6: any b > 0, Kd > 0 converges", [_fmt(dev["nadf_small_b"])]),
    ]
    b_star = math.sqrt(1 + math.cos(2 * math.pi / 5))
    ratio = nadf.Tc_time_s / si.Tc_time_s if nadf.Tc_time_s and si.Tc_time_s else None
    md = f"""{_setup_text(base)} The Fig. 19 graph: agent i follows agent i+1 mod 5.

{_table(rows, ["largest path deviation from Fig. 20 (m)"])}

* **Plain damping.** On this directed 5-cycle the linear system Ẍ = (P − I)X − bẊ is
  stable only for b > √(1 + cos 72°) = {b_star:.3f} (the slowest cycle mode
  μ = e^(2πi/5) − 1 needs b² > (Im μ)²/(−Re μ)); b = 0.5 grows without bound
  (stopped once the diameter exceeded 1000× its start), as in Fig. 21.
* **NADF, Kd = 150, b = 2** converges and its paths stay within
  {_fmt(dev['nadf'])} m of the single-integrator paths (Kd = 0: {_fmt(dev['kd0'])} m), so
  Fig. 22's claim holds. The *rate* does not: along the guidance NADF leaves only b, so
  the steady speed is |Uc|/b — half the single-integrator speed at b = 2 — and Tc is
  {_fmt(ratio)}× the single-integrator Tc. The paper's "convergence rate is also
  unaffected" holds only in the sense that Kd does not slow it further.
* **Eq. 35 sign.** These results use Φ(−Ucᵀ Ẋ) (motion along Uc free). With the printed
  Φ(Ucᵀ Ẋ) and Kd = 150, motion along the guidance would be damped by b + Kd = 152 and
  the agents would crawl at |Uc|/152: nothing like Fig. 22.
* Control effort of the NADF run (Fig. 23): largest {_fmt(float(nadf.effort_m.max()))}
  at t = {_fmt(float(nadf.time_s[int(np.argmax(nadf.effort_m))]))} s (at t = 0,
  Ud = Uc while Ẋ = 0); after the first 2 s it never exceeds
  {_fmt(float(nadf.effort_m[round(2 / base.dt_s):].max()))}.
* **Prop. 6's proof.** Eq. 42's first line uses V̇ = −Gᵀ Ḣ, i.e. G = −∇V. That holds
  for a symmetric graph (V = ½ Σ_edges |X_i − X_j|²; the unit tests check eq. 42 along a
  run on one), but not for the directed Fig. 19 cycle, whose converse-Lyapunov V is not
  a potential of G; so the proof does not cover this experiment as written. The runs
  converge nonetheless.
* NADF with b = 0.5 also converges (Prop. 6 says any b > 0), while plain damping with
  the same b diverges: the anisotropic term, not b, is what stabilises the group. It
  pays in effort: {_fmt(float(nadf_small_b.effort_m.max()))} m/s² at most, because the
  weakly damped agents reach higher speeds and NADF brakes them with Kd·|Ẋ⊥| when their
  guidance turns.
"""
    return Section("fig20_24", "Figs. 20-24: double integrators on the Fig. 19 graph", md,
                   [f1, f2])


# --------------------------------------------------------------------------- Fig. 25


def fig25(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    base = _base(quick)
    _say(progress, "fig 25: saturation |u| <= 1")
    free = run(base, START_5)
    sat = run(replace(base, saturation=1.0), START_5)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    _traj(axes[0], sat, "Fig. 25: NADF with |u_k| ≤ 1 (grey: unsaturated)", ref=free)
    _diam(axes[1], [("unsaturated", free), ("|u| ≤ 1", sat)], "largest inter-agent distance")
    _controls(axes[2], sat, 0, "applied control of agent 1, saturated (m/s²)")
    f1 = _save(fig, out_dir, "fig25_saturation.png")
    fx, fy = free.control_max_abs
    T = free.trajectory_steps.size
    frac = float((np.abs(sat.control_trajectory) >= 1.0 - 1e-12).any(axis=2).mean())
    rows = [_row("NADF, unsaturated", free, "max fx = 15.5, fy = 12.5",
                 [f"fx {fx:.3g}, fy {fy:.3g}", "—"]),
            _row("NADF, |u_k| ≤ 1", sat, "minimal effect on reaching a meeting point",
                 ["≤ 1", f"{100 * frac:.0f}% of agent-samples"])]
    md = f"""{_setup_text(base)} Fig. 22's run with every control component clipped to ±1.

{_table(rows, ["max |u| per component", "time at the limit"])}

The limit is {100 * (1 - 1 / max(fx, fy)):.0f}% below the largest unsaturated force
(the paper: "more than 80% saturation"). Saturated, the group still converges; Tc grows
from {_fmt(free.Tc_time_s)} s to {_fmt(sat.Tc_time_s)} s, and the paths stay within
{_fmt(_path_deviation(sat, free))} m of the unsaturated ones ({T} samples compared).
"""
    return Section("fig25", "Fig. 25: actuator saturation", md, [f1])


# --------------------------------------------------------------------------- Figs. 26-27


def fig26_27(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    base = _base(quick, t_max_s=250.0 if quick else 400.0)
    runs = []
    for d in (0.0, 0.5, 1.0, 2.0):
        _say(progress, f"figs 26-27: delay {d:g} s")
        runs.append((d, run(replace(base, delay_s=d), START_5)))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    _traj(axes[0], runs[-1][1], "Fig. 26: NADF with a 2 s delay (grey: no delay)",
          ref=runs[0][1])
    _diam(axes[1], [(f"delay {d:g} s", r) for d, r in runs],
          "Fig. 27: largest inter-agent distance vs delay")
    f1 = _save(fig, out_dir, "fig26_27_delay.png")
    rows = [_row(f"NADF, delay {d:g} s", r,
                 "reaches a meeting point; only convergence is slower" if d else "converges")
            for d, r in runs]
    md = f"""{_setup_text(base)} Fig. 22's run; every agent hears its neighbour's position
d seconds old (its own position is current). Before t = 0 agents hear the start positions.

{_table(rows)}

All delays converge here, more slowly as the delay grows, as the paper reports. For the
linear part this is expected: with b = 2, |1 − ω² + i·b·ω| ≥ 1 for every ω, so
s² + bs + 1 = e^(−sτ)·λ_k (|λ_k| = 1) has no root on the imaginary axis for any delay τ.
"""
    return Section("fig26_27", "Figs. 26-27: communication delay", md, [f1])


# --------------------------------------------------------------------------- Figs. 28-29


def fig28_29(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    base = _base(quick, t_max_s=150.0 if quick else 300.0, drift=DRIFT)
    _say(progress, "figs 28-29: drift, drift + 2 s delay")
    drift = run(base, START_5)
    both = run(replace(base, delay_s=2.0), START_5)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    _traj(axes[0], drift, "Fig. 28: NADF with drift forces")
    _traj(axes[1], both, "Fig. 29: drift and a 2 s delay")
    _diam(axes[2], [("drift", drift), ("drift + 2 s delay", both)],
          "largest inter-agent distance")
    f1 = _save(fig, out_dir, "fig28_29_drift.png")

    def late_velocity(r: SimResult) -> np.ndarray:
        return r.state_trajectory[-1, :, 2:].mean(axis=0)

    rows = [_row("NADF + drift (Fig. 28)", drift, "reaches consensus",
                 [np.array2string(late_velocity(drift), precision=3)]),
            _row("NADF + drift + 2 s delay (Fig. 29)", both, "reaches a rendezvous location",
                 [np.array2string(late_velocity(both), precision=3)])]
    f = np.array(DRIFT)
    md = f"""{_setup_text(base)} Fig. 22's run with the paper's constant drift forces
f_d = {[tuple(x) for x in DRIFT]} (per unit mass, added after the actuator).

{_table(rows, ["final group velocity (m/s)"])}

**This disagrees with the paper.** The group does not meet at a point: it settles into a
rigid formation, final diameter {_fmt(drift.summary()['diameter_final'])} m (without
delay) and {_fmt(both.summary()['diameter_final'])} m (with), well below the start
({_fmt(drift.diameter_m[0])} m) but far above δ, moving at a common velocity of only
{_fmt(float(np.linalg.norm(late_velocity(drift))))} m/s (NADF damps with b + Kd every
agent whose guidance is not along that velocity). The residual spread is forced by the
model: in a steady formation every agent has the same velocity v and no acceleration, so
Uc_i − b·v − Kd·Un_i + f_i = 0. If all agents met, every Uc_i = 0, hence Un_i = v and
f_i = (b + Kd)·v for every i, which needs all drift forces equal; the paper's are not
(they sum to {f.sum(axis=0).tolist()}). A proportional guidance cannot cancel unequal
constant forces without an integral term. Whether the paper's Fig. 28 hides a residual
spread of this size at its plotting scale cannot be told from the text.
"""
    return Section("fig28_29", "Figs. 28-29: external drift forces", md, [f1])


# --------------------------------------------------------------------------- Fig. 30


def fig30(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    t_max = 60.0 if quick else 200.0
    base = _base(quick, t_max_s=t_max, leader_speed_mps=0.2, leader_amplitude_m=2.0,
                 leader_period_s=20.0)
    runs = []
    for path in ("linear", "sine"):
        _say(progress, f"fig 30: leader {path}")
        runs.append((path, run(replace(base, leader_path=path), START_5)))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, (path, r) in zip(axes[:2], runs, strict=True):
        _traj(ax, r, f"Fig. 30: agent 5 driven along a {path} path")
    for path, r in runs:
        axes[2].plot(r.time_s, r.tracking_error_m, label=path)
    axes[2].set_xlabel("t (s)")
    axes[2].set_ylabel("largest follower distance from agent 5 (m)")
    axes[2].grid(alpha=0.3)
    axes[2].legend(fontsize=7)
    f1 = _save(fig, out_dir, "fig30_tracking.png")
    lag = 4 * base.b * base.leader_speed_mps / base.gain
    rows = []
    for path, r in runs:
        s = r.summary()
        rows.append("| " + " | ".join([
            f"leader {path}", _fmt(s["tracking_error_max_m"]),
            _fmt(s["tracking_error_late_max_m"]), _fmt(s["tracking_error_final_m"]),
            _fmt(s.get("max_control_effort")), "the other four closely track it"]) + " |")
    table = "\n".join(["| run | largest follower distance (m) | same, second half (m) | "
                       "final (m) | largest control effort | paper |",
                       "|---|---|---|---|---|---|", *rows])
    md = f"""{_setup_text(base)} NADF (Kd = 150, b = 2) on the Fig. 19 graph; agent 5 is
moved directly: x = x0 + v·t (v = {base.leader_speed_mps:g} m/s), and for the sine also
y = y0 + A·sin(2πt/T) (A = {base.leader_amplitude_m:g} m, T = {base.leader_period_s:g} s).
The paper gives no speeds; "converged" is not the criterion here, tracking is.

{table}

The followers track with a steady lag. For the linear path it is predictable: at a common
velocity v along the guidance NADF adds nothing, so each link carries Uc = b·v, i.e. a
gap of b·v/a, and agent 1, four links from the leader, trails by 4·b·v/a = {lag:.3g} m
(measured: {_fmt(runs[0][1].summary()['tracking_error_final_m'])} m). With b = 2 that
is twice the single-integrator lag.
"""
    return Section("fig30", "Fig. 30: cooperative tracking of a driven agent", md, [f1])


# --------------------------------------------------------------------------- Figs. 31-35


def fig31_35(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    base = _base(quick, graph=None, eps_m=1.0, L=1)
    _say(progress, "figs 31-35: nearest-neighbour protocol")
    si = run(replace(base, dynamics="single_integrator", hold_s=0.0), START_5)
    di = run(base, START_5)
    sat = run(replace(base, saturation=1.0), START_5)
    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    _traj(axes[0, 0], si, "Fig. 31: single integrators, protocol (ε = 1 m, L = 1)")
    _traj(axes[0, 1], di, "Fig. 32: NADF double integrators (grey: Fig. 31)", ref=si)
    _traj(axes[0, 2], sat, "Fig. 34: same with |u_k| ≤ 1 (grey: Fig. 31)", ref=si)
    _controls(axes[1, 0], di, 4, "Fig. 33: control signals of agent 5 (m/s²)")
    _controls(axes[1, 1], sat, 4, "Fig. 35: agent 5, saturated (m/s²)")
    _diam(axes[1, 2], [("single", si), ("NADF", di), ("NADF, |u| ≤ 1", sat)],
          "largest inter-agent distance")
    f1 = _save(fig, out_dir, "fig31_35_protocol.png")
    rows = [_row("single integrators (Fig. 31)", si, "converges", ["—"]),
            _row("NADF Kd = 150, b = 2 (Fig. 32-33)", di,
                 "paths almost identical to Fig. 31", [_fmt(_path_deviation(di, si))]),
            _row("NADF, |u_k| ≤ 1 (Fig. 34-35)", sat, "trajectories not significantly affected",
                 [_fmt(_path_deviation(sat, si))])]
    md = f"""{_setup_text(base)} The priority nearest-neighbour protocol (eq. 4, ε = 1 m,
L = 1) chooses each agent's neighbour afresh at every step, instead of the fixed graph.

{_table(rows, ["largest path deviation from Fig. 31 (m)"])}

With the protocol the neighbour can switch, and then Uc turns abruptly; NADF answers a
switch with a force of about Kd·|Ẋ⊥|, which is where this run's largest effort comes
from (see Fig. 33's spikes), far above the initial |Uc|. Saturation clips those spikes.
"""
    return Section("fig31_35", "Figs. 31-35: the nearest-neighbour protocol", md, [f1])


# --------------------------------------------------------------------------- Figs. 36-39


def fig36_39(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    dt = 0.01
    ang = 2 * np.pi * np.arange(5) / 5
    X0 = np.column_stack([np.cos(ang), np.sin(ang)])
    wide = CarParams(max_steer_rad=math.radians(85.0))
    real = CarParams(max_steer_rad=math.radians(35.0))
    base = SimConfig(dynamics="car", graph="cycle", K1=0.5, gain=1.0, dt_s=dt, delta_m=0.05,
                     hold_s=2.0, max_steps=round((60.0 if quick else 120.0) / dt),
                     stall_window_s=20.0, record_every=5, heading_rad=0.0)
    runs = {}
    for K2 in (4.0, 10.0):
        for name, car in (("85°", wide), ("35°", real)):
            _say(progress, f"figs 36-39: cars K2 = {K2:g}, steering ±{name}")
            runs[(K2, name)] = run(replace(base, K2=K2, car=car), X0)
    r4, r10 = runs[(4.0, "85°")], runs[(10.0, "85°")]
    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    _traj(axes[0, 0], r4, "Fig. 36: cars, K1 = 0.5, K2 = 4 (steering ±85°)")
    _traj(axes[0, 1], r10, "Fig. 39: K1 = 0.5, K2 = 10 (steering ±85°)")
    _traj(axes[0, 2], runs[(4.0, "35°")], "K2 = 4 with a ±35° steering stop (not in paper)")
    t = r4.trajectory_steps * dt
    th = r4.state_trajectory[:, 4, 2]
    uc = r4.guidance_trajectory[:, 4]
    axes[1, 0].plot(t, np.degrees(th), label="θ, agent 5")
    axes[1, 0].plot(t, np.degrees(np.arctan2(uc[:, 1], uc[:, 0])), "--", label="arg Uc")
    axes[1, 0].set_title("Fig. 37: orientation of agent 5 (deg), K2 = 4", fontsize=9)
    axes[1, 0].set_xlabel("t (s)")
    axes[1, 0].legend(fontsize=7)
    axes[1, 0].grid(alpha=0.3)
    _controls(axes[1, 1], r4, 4, "Fig. 38: control signals of agent 5 (ω_h rad/s, φ rad)")
    _diam(axes[1, 2], [(f"K2 = {k:g}, ±{n}", r) for (k, n), r in runs.items()],
          "largest inter-agent distance")
    f1 = _save(fig, out_dir, "fig36_39_cars.png")

    def heading_err(r: SimResult) -> float:
        u = r.guidance_trajectory[:, 4]
        th = r.state_trajectory[:, 4, 2]
        e = np.angle(np.exp(1j * (np.arctan2(u[:, 1], u[:, 0]) - th)))
        n = e.size
        return float(np.degrees(np.abs(e[n // 10: n // 2]).mean()))

    rows = []
    for (K2, name), r in runs.items():
        paper = ("converge (Fig. 36)" if K2 == 4 else "better aligned, improved (Fig. 39)") \
            if name == "85°" else "not in the paper"
        rows.append(_row(f"K2 = {K2:g}, steering ±{name}", r, paper,
                         [_fmt(heading_err(r))]))
    md = f"""Setup: five cars on the unit circle, all heading +x, the Fig. 19 graph, gain
a = 1, K1 = 0.5, kinematic bicycle with r = 5 cm, Ln = 25 cm, dt = control period
= 10 ms, δ = 0.05 m held 2 s. The paper only bounds the steering by |φ| < π/2; runs
with ±85° stand for that, runs with a ±35° stop (typical for a real car) are added.

{_table(rows, ["mean |arg Uc − θ|, agent 5, early (deg)"])}

* With nearly unlimited steering the cars converge, and K2 = 10 keeps the heading closer
  to arg Uc and converges sooner than K2 = 4, as the paper says.
* **With a realistic steering stop they do not rendezvous.** Speed is K1·|Uc|, which
  shrinks as the group closes, but the turning radius can never be below
  Ln / tan φ_max ({real.wheelbase_m / math.tan(real.max_steer_rad):.2f} m at 35°), so
  once the group is smaller than a few turning radii the cars circle around each other
  instead of closing. Prop. 7's argument assumes θ ≈ arg Uc is achievable (the turn rate
  K2·Δθ is always available); a bounded steering angle breaks that at low speed.
* Eq. 48's printed ω = r·Ln·ω_h·tan φ is not used (units m·rad/s); ω = v·tan φ / Ln.
"""
    return Section("fig36_39", "Figs. 36-39: car-like UGVs", md, [f1])


# --------------------------------------------------------------------------- Figs. 40-43


def fig40_43(out_dir: Path, quick: bool, progress: Progress = None) -> Section:
    dt = 0.02
    X0 = np.array([[0.0, 0.0, 100.0], [300.0, -400.0, 100.0]])
    lam0 = np.array([[20.0, 0.0, 0.0], [20.0, 0.0, math.pi / 2]])
    base = SimConfig(dynamics="pointmass_aircraft", eps_m=0.0, L=1, gain=1.0, dt_s=dt,
                     delta_m=1.0, max_steps=round((60.0 if quick else 300.0) / dt),
                     stall_window_s=0.0, record_every=5, dxm_every_s=1.0)
    _say(progress, "figs 40-43: two point-mass aircraft")
    # With two agents the priority protocol (L = 1) always picks the other one, so the
    # mutual pairing is the graph ((1,), (0,)).
    mutual = run(replace(base, graph=((1,), (0,))), X0, initial_state=lam0)
    follow = run(replace(base, graph=((), (0,))), X0, initial_state=lam0)

    def headings(r: SimResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        st = r.state_trajectory
        d = np.degrees(np.abs(np.angle(np.exp(1j * (st[:, 1, 5] - st[:, 0, 5])))))
        sep = np.linalg.norm(st[:, 1, :3] - st[:, 0, :3], axis=1)
        return r.trajectory_steps * dt, d, sep

    fig = plt.figure(figsize=(13, 8))
    for k, (name, r) in enumerate((("both follow each other (L = 1)", mutual),
                                   ("jet 2 follows jet 1", follow))):
        ax = fig.add_subplot(2, 3, 1 + 3 * k, projection="3d")
        for i in range(2):
            P = r.trajectory_m[:, i]
            ax.plot(P[:, 0], P[:, 1], P[:, 2], lw=0.8, label=f"jet {i + 1}")
        ax.set_title(f"Fig. 40: {name}", fontsize=9)
        ax.legend(fontsize=7)
        t, d, sep = headings(r)
        ax2 = fig.add_subplot(2, 3, 2 + 3 * k)
        ax2.plot(t, d, label="|ψ2 − ψ1| (deg)")
        ax2.plot(t, sep / 10, label="separation / 10 (m)")
        ax2.set_xlabel("t (s)")
        ax2.legend(fontsize=7)
        ax2.grid(alpha=0.3)
        ax3 = fig.add_subplot(2, 3, 3 + 3 * k)
        ctl = r.control_trajectory[:, 1]
        ax3.plot(t, np.degrees(ctl[:, 2]), label="bank η (deg)")
        ax3.plot(t, ctl[:, 0], label="F_T (N)")
        ax3.plot(t, ctl[:, 1], label="F_N (N)")
        ax3.set_title("Figs. 41-43: jet 2 controls", fontsize=9)
        ax3.set_xlabel("t (s)")
        ax3.legend(fontsize=7)
        ax3.grid(alpha=0.3)
    f1 = _save(fig, out_dir, "fig40_43_aircraft.png")

    rows = []
    for name, r in (("mutual (each follows the other)", mutual),
                    ("jet 2 follows jet 1", follow)):
        t, d, sep = headings(r)
        late = slice(d.size // 2, None)
        c = r.control_trajectory[:, 1]
        z = r.trajectory_m[:, :, 2]
        rows.append("| " + " | ".join([
            name, f"{d[late].mean():.0f}° (range {d[late].min():.0f}-{d[late].max():.0f}°)",
            f"{sep[late].min():.0f}-{sep[late].max():.0f}",
            f"{np.degrees(np.abs(c[:, 2]).max()):.0f}°",
            f"{c[:, 0].min():.0f} … {c[:, 0].max():.0f}", f"{c[:, 1].max():.0f}",
            f"{z.min():.0f}-{z.max():.0f}"]) + " |")
    g = base.aircraft_gains

    def summary3(r: SimResult) -> tuple[float, float, float]:
        _, d, sep = headings(r)
        return float(d[d.size // 2:].mean()), float(d[-1]), float(sep[-1])

    hd_mutual, hd_follow = summary3(mutual), summary3(follow)
    table = "\n".join(["| pairing | heading difference, second half | separation, second "
                       "half (m) | jet 2 max bank | jet 2 F_T (N) | jet 2 max F_N (N) | "
                       "altitude range (m) |", "|---|---|---|---|---|---|---|", *rows])
    md = f"""Setup: two point-mass aircraft (eq. 58, m = {base.aircraft.mass_kg:g} kg)
airborne at 100 m, 20 m/s, headings 0° and 90°, 500 m apart; guidance Uc = a(X_j − X_i),
a = 1 1/s, made feasible (speed {g.v_min_mps:g}-{g.v_max_mps:g} m/s, climb
±{math.degrees(g.climb_max_rad):.0f}°), then the gradient law of eqs. 61-64 with
J_u = ∂Q/∂U (erratum: the printed ∂F/∂U is identically zero), bank ±
{math.degrees(g.bank_max_rad):.0f}°, dt = 20 ms. (No runway model: the paper's "taking
off" is not reproduced; both start in the air.)

{table}

What happens:

* **Mutual rendezvous (what eq. 4 gives two agents):** the heading difference averages
  {hd_mutual[0]:.0f}° over the second half and ends at {hd_mutual[1]:.0f}°. A fixed-wing
  aircraft cannot stop at the meeting point (v ≥ v_min), so the two close, overshoot,
  turn back and cross again, mostly flying in nearly opposite directions: the
  rendezvous guidance asks for a point, and an aircraft can only pass through it.
* **One-way following (jet 2 follows jet 1, which has no neighbour and holds its
  course at v_min):** the heading difference averages {hd_follow[0]:.0f}° over the
  second half and ends at {hd_follow[1]:.1f}°; jet 2 settles on jet 1's heading and
  trails it at {hd_follow[2]:.0f} m, where |Uc| = a·d meets the feasible speed range.
  This is the reading of Fig. 40 ("synchronising their orientation") our runs support.
* The velocity of each aircraft converges to its *feasible* guidance wherever that is
  steady (unit tests). Measured over both runs: largest |bank|
  {max(np.degrees(np.abs(r.control_trajectory[:, :, 2])).max() for r in (mutual, follow)):.1f}°
  (limit ±{math.degrees(g.bank_max_rad):.0f}°), airspeed
  {min(r.state_trajectory[:, :, 3].min() for r in (mutual, follow)):.1f}-\
{max(r.state_trajectory[:, :, 3].max() for r in (mutual, follow)):.1f} m/s
  (envelope {g.v_min_mps:g}-{g.v_max_mps:g} m/s).
"""
    return Section("fig40_43", "Figs. 40-43: point-mass aircraft", md, [f1])


EXPERIMENTS: dict[str, Experiment] = {
    e.key: e for e in (
        Experiment("fig20_24", "Double integrators on the Fig. 19 graph", "20-24", fig20_24),
        Experiment("fig25", "Actuator saturation", "25", fig25),
        Experiment("fig26_27", "Communication delay", "26-27", fig26_27),
        Experiment("fig28_29", "External drift forces", "28-29", fig28_29),
        Experiment("fig30", "Cooperative tracking", "30", fig30),
        Experiment("fig31_35", "The nearest-neighbour protocol", "31-35", fig31_35),
        Experiment("fig36_39", "Car-like UGVs", "36-39", fig36_39),
        Experiment("fig40_43", "Point-mass aircraft", "40-43", fig40_43),
    )
}


def main(argv: list[str] | None = None) -> int:
    """Stand-alone report of section V: ``python -m rdv.paper.sec5 --out DIR``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/paper-sec5"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", nargs="*", choices=list(EXPERIMENTS), default=None)
    args = ap.parse_args(argv)
    parts = ["# Section V: dynamical agents\n"]
    t_all = time.perf_counter()
    for key, exp in EXPERIMENTS.items():
        if args.only and key not in args.only:
            continue
        t0 = time.perf_counter()
        sec = exp.run(args.out, args.quick, lambda m: print(f"  {m}", flush=True))
        dt = time.perf_counter() - t0
        print(f"{key}: {dt:.1f} s", flush=True)
        parts.append(f"## {sec.title}\n\n{sec.markdown}\n")
        parts += [f"![{p.stem}]({p.name})\n" for p in sec.figures]
    (args.out / "report.md").write_text("\n".join(parts))
    print(f"total {time.perf_counter() - t_all:.1f} s -> {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
