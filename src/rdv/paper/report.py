"""``rdv paper``: reproduce the paper's results with the software itself.

Writes ``DIR/report.md`` and PNG figures. Each experiment re-runs the whole-swarm
simulator (:func:`rdv.sim.core.run`: the same guidance functions as the agent processes)
and puts every measured value beside the paper's. Where they disagree the report says
so; nothing here is tuned toward the paper's numbers.

Sections II-III (single integrators) live here: fig1, table1 (with figs. 13-15), table2,
fig12 and fig11. Section V (dynamical agents, figs. 20-43) lives in
:mod:`rdv.paper.sec5`.

Choices the paper leaves open, the same for every single-integrator experiment:

* time step dt = 0.02 s, explicit Euler (the paper counts "time steps" but gives no step
  size; dt·Σa ≤ 1 keeps each Euler update a convex combination up to L = 50 with a = 1);
* gain a_ij = 1 1/s for every rank; start positions uniform in a 30 m × 30 m box (the box
  of table 1; the paper names no other) drawn from numpy's default_rng(seed);
* converged when the swarm diameter is ≤ δ = 0.1 m (for single integrators under Euler
  with dt·Σa ≤ 1 the convex hull never grows, so the first time the diameter reaches δ
  is Tc of eq. 26);
* a run that stops shrinking (diameter change < 1e-9 relative over 20 s of sim time)
  is stopped and counted as not converged.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rdv.comms.config import ConfigError
from rdv.sim.core import SimConfig, SimResult
from rdv.sim.core import run as sim_run

__all__ = ["EXPERIMENTS", "add_arguments", "main", "write_report"]

DT_S = 0.02
DELTA_M = 0.1
BOX_M = 30.0


def _lazy_plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _sec5():
    from rdv.paper import sec5

    return sec5


@dataclass
class Runs:
    """Results of one configuration over several seeds."""

    label: str
    results: list[SimResult]

    def values(self, key: str) -> np.ndarray:
        return np.array([np.nan if r.summary()[key] is None else r.summary()[key]
                         for r in self.results], dtype=float)

    @property
    def converged_fraction(self) -> float:
        return float(np.mean([r.converged for r in self.results]))


def _base(**kw) -> SimConfig:
    cfg = dict(box_m=BOX_M, gain=1.0, dt_s=DT_S, delta_m=DELTA_M, integrator="euler",
               stall_window_s=20.0, max_steps=15_000)
    cfg.update(kw)
    return SimConfig(**cfg)


@dataclass
class _RrdTarget:
    """Where ``--rrd`` recordings go: ``<base stem>.<what>-<k>.rrd`` beside ``base``."""

    base: Path
    counts: dict[str, int] = field(default_factory=dict)
    written: list[Path] = field(default_factory=list)


_RRD: ContextVar[_RrdTarget | None] = ContextVar("rdv_paper_rrd", default=None)


def record_run(result: SimResult, what: str) -> Path | None:
    """With ``--rrd``: write a run that kept its trajectory as a Rerun recording."""
    target = _RRD.get()
    if target is None or result.config.record_every <= 0 or result.trajectory_m.size == 0:
        return None
    from rdv.monitor.rerun_log import save_sim_rrd

    k = target.counts.get(what, 0)
    target.counts[what] = k + 1
    path = target.base.with_name(f"{target.base.stem}.{what}-{k}.rrd")
    save_sim_rrd(result, path, name=f"rdv paper {what} #{k}")
    target.written.append(path)
    return path


def _many(configs: Sequence[SimConfig], say: Callable[[str], None], what: str) -> list[SimResult]:
    out = []
    for k, cfg in enumerate(configs):
        say(f"{what}: run {k + 1}/{len(configs)} (N = {cfg.n_agents}, ε = {cfg.eps_m:g}, "
            f"L = {cfg.L}, seed {cfg.seed})")
        out.append(sim_run(cfg))
        record_run(out[-1], what)
    return out


def _mean_sd(x: np.ndarray, nd: int = 3) -> str:
    x = np.asarray(x, dtype=float)
    ok = x[np.isfinite(x)]
    if ok.size == 0:
        return "—"
    if ok.size == 1:
        return f"{ok[0]:.{nd}g}"
    return f"{ok.mean():.{nd}g} ± {ok.std(ddof=1):.{nd - 1 if nd > 1 else 1}g}"


def _table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _save(fig, out_dir: Path, name: str) -> Path:
    plt = _lazy_plt()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / name
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _seeds(quick: bool, full: int = 5, fast: int = 1) -> list[int]:
    return list(range(fast if quick else full))


def _verdict(ok: bool) -> str:
    return "**agrees**" if ok else "**differs**"


# --------------------------------------------------------------------------- fig 1


def fig1(out_dir: Path, quick: bool, say: Callable[[str], None]):
    """Conventional protocol (ε = 0), N = 50: fraction of seeds converging for L = 1..12."""
    # L = 1..12 as in the paper, and (full run) a few larger L to find where it does converge.
    Ls = [1, 4, 8, 12] if quick else [*range(1, 13), 16, 20, 25, 30]
    seeds = _seeds(quick, full=10, fast=2)
    runs = {}
    for L in Ls:
        cfgs = [_base(n_agents=50, eps_m=0.0, L=L, seed=s) for s in seeds]
        runs[L] = Runs(f"L = {L}", _many(cfgs, say, "fig1"))
    rows = []
    for L in Ls:
        tc = runs[L].values("Tc_steps")
        rows.append([str(L), "no" if L < 10 else "yes",
                     f"{runs[L].converged_fraction:.0%} of {len(seeds)}",
                     _mean_sd(tc) if np.isfinite(tc).any() else "—"])
    all_conv = [L for L in Ls if runs[L].converged_fraction == 1.0]
    some_fail = [L for L in Ls if runs[L].converged_fraction < 1.0]
    L_need = min((L for L in all_conv if all(L2 not in some_fail for L2 in Ls if L2 >= L)),
                 default=None)
    plt = _lazy_plt()
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.bar(Ls, [runs[L].converged_fraction for L in Ls], color="tab:blue", label="measured")
    ax.axvline(9.5, color="tab:red", ls="--", label="paper: L ≥ 10 needed")
    ax.set_xlabel("L (neighbours)")
    ax.set_ylabel(f"fraction of {len(seeds)} seeds converged")
    ax.set_title("Fig. 1: conventional protocol (ε = 0), N = 50", fontsize=9)
    ax.set_xticks(Ls)
    ax.legend(fontsize=8)
    f = _save(fig, out_dir, "fig1_conventional.png")
    ok = L_need == 10
    md = f"""N = 50, ε = 0 (eq. 2, no priority zone), {len(seeds)} seeds per L, at most
{_base().max_steps} steps. Paper: "each agent has to communicate with at least 20% of the
group (L = 10) in order for an agreement to be reached".

{_table(["L", "paper: converges", "measured: converged", "Tc (steps), converged runs"], rows)}

Smallest L from which every seed converged (for it and every larger L tested):
**{L_need if L_need is not None else f"none up to L = {Ls[-1]}"}**; paper: 10.
{_verdict(ok)}{"" if ok else " on the threshold"}. The qualitative claim, that the
conventional protocol fails for small L and needs a large fraction of the swarm as
neighbours, {"holds" if runs[Ls[0]].converged_fraction == 0 else "does not hold"} here:
with L = 1 {runs[Ls[0]].converged_fraction:.0%} of seeds converge (the swarm splits into
groups that each converge to their own point and never meet).
"""
    return "Fig. 1: the conventional protocol needs many neighbours", md, [f]


# --------------------------------------------------------------------------- table 1

PAPER_TABLE1 = {  # ε: (dxm initial, dxm max, dL, Δ, Tc steps)
    0.05: (4, 15.2, 26.7, 0.9, 550), 0.5: (3.9, 13.3, 26.6, 0.064, 560),
    1.0: (4, 15.6, 27.9, 0.074, 550), 1.5: (4, 13.9, 26.1, 0.077, 510),
    2.0: (4, 9.94, 35.1, 0.07, 530), 2.5: (4.8, 7.61, 32.22, 0.071, 590),
    3.0: (4.7, 5.97, 28.77, 0.066, 570), 3.5: (4.9, 6.39, 25.9, 0.073, 510),
    4.0: (5, 7.19, 24.8, 0.07, 490),
}
PAPER_TABLE2 = {  # L: (dxm initial, dxm max, dL, Δ, Tc steps)
    1: (4, 15.6, 27.6, 0.0622, 550), 2: (4, 13.1, 23.4, 7.3, 270), 3: (4, 15.9, 24.5, 4.3, 180),
    4: (4, 13.4, 28.3, 6.2, 135), 5: (4, 15.3, 24.7, 5.2, 110), 6: (4, 14.1, 24.3, 5.5, 85),
    7: (4, 15.2, 25.4, 6.2, 78), 8: (4, 15, 24.3, 6.1, 69), 9: (4, 14.9, 30.9, 8, 60),
    20: (4, 12.1, 23.1, 10.7, 27), 30: (4, 9.9, 23.2, 12.1, 18), 40: (4, 4.5, 35.1, 13.2, 13),
}
_COLS = [("dxm_initial", "d_xm initial"), ("dxm_max", "d_xm max"), ("dL", "dL"),
         ("Delta", "Δ"), ("Tc_steps", "Tc (steps)")]


def _paper_rows(label: str, keys: list, paper: dict, runs: dict[float, Runs]) -> list[list[str]]:
    rows = []
    for k in keys:
        row = [f"{k:g}"]
        for c, (key, _) in enumerate(_COLS):
            row.append(f"{paper[k][c]:g} / {_mean_sd(runs[k].values(key))}")
        row.append(f"{runs[k].converged_fraction:.0%}")
        rows.append(row)
    return rows


def table1(out_dir: Path, quick: bool, say: Callable[[str], None]):
    """ε sweep, N = 200, 30 × 30 box, L = 1; figs. 13-15 from the same runs."""
    eps_list = [1.0, 3.0] if quick else list(PAPER_TABLE1)
    seeds = _seeds(quick)
    runs: dict[float, Runs] = {}
    for eps in eps_list:
        cfgs = [_base(n_agents=200, eps_m=eps, L=1, seed=s, max_steps=40_000,
                      record_every=1 if (s == 0 and eps == 1.0) else 0) for s in seeds]
        runs[eps] = Runs(f"ε = {eps:g}", _many(cfgs, say, "table1"))
    rows = _paper_rows("ε", eps_list, PAPER_TABLE1, runs)
    head = ["ε (m)"] + [f"{n}: paper / measured" for _, n in _COLS] + ["converged"]

    # Claims of section V about table 1, checked on the measurements.
    dmax = {e: np.nanmean(runs[e].values("dxm_max")) for e in eps_list}
    d0 = {e: np.nanmean(runs[e].values("dxm_initial")) for e in eps_list}
    tc = {e: _nanmean(runs[e].values("Tc_steps")) for e in eps_list}
    tc_ok = [v for v in tc.values() if np.isfinite(v)]
    slow = [e for e in eps_list if runs[e].converged_fraction < 1.0]
    low = [e for e in eps_list if e <= 1.5]
    growth_low = min(dmax[e] / d0[e] for e in low) if low else float("nan")
    high = [e for e in eps_list if e >= 3.0]
    bounded = all(np.nanmax(runs[e].values("dxm_max")) < 2 * e for e in high)
    tc_spread = (max(tc_ok) - min(tc_ok)) / np.mean(tc_ok) if tc_ok else float("nan")
    paper_delta = np.mean([PAPER_TABLE1[e][3] for e in eps_list])
    our_delta = np.nanmean([np.nanmean(runs[e].values("Delta")) for e in eps_list])

    plt = _lazy_plt()
    figs = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), sharey=False)
    for ax, eps, name in ((axes[0], 1.0, "13"), (axes[1], 3.0, "14")):
        if eps in runs:
            r = runs[eps].results[0]
            t = np.arange(r.dxm_m.size) * r.config.dt_s
            ax.plot(t, r.dxm_m, lw=1)
            ax.axhline(2 * eps, color="tab:red", ls="--", lw=0.8, label="2ε (eq. 25)")
            ax.set_title(f"Fig. {name}: d_xm vs time, ε = {eps:g}, N = 200, L = 1",
                         fontsize=9)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("d_xm (m)")
            ax.legend(fontsize=8)
    figs.append(_save(fig, out_dir, "fig13_14_dxm.png"))
    if 1.0 in runs:
        r = runs[1.0].results[0]
        t = r.trajectory_steps * r.config.dt_s
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.plot(t, r.trajectory_m[:, 0, 0], label="x")
        ax.plot(t, r.trajectory_m[:, 0, 1], label="y")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("position (m)")
        ax.set_title("Fig. 15: x and y of agent 1, N = 200, L = 1, ε = 1", fontsize=9)
        ax.legend(fontsize=8)
        figs.append(_save(fig, out_dir, "fig15_agent1.png"))

    md = f"""N = 200 uniform in a 30 m × 30 m box, L = 1, {len(seeds)} seed(s) per ε; each
cell is *paper / measured* (mean ± sample s.d. over seeds). Tc in steps of dt = {DT_S} s.

{_table(head, rows)}

Claims in the text, checked on these runs:

* "a considerable growth in d_xm for low values of ε": for ε ≤ 1.5, d_xm max is at least
  {growth_low:.2g}× its initial value. {_verdict(growth_low > 1.5)}.
* "At ε = 3 condition 25 is satisfied ... d_xm for ε ≥ 3 [stays] less than 2ε": every run
  with ε ≥ 3 kept d_xm < 2ε: {_verdict(bounded)} ({", ".join(f"ε = {e:g}: max "
  f"{np.nanmax(runs[e].values('dxm_max')):.3g} m" for e in high) or "no ε ≥ 3 run"}).
* "The changes in ε has minimal effect on the time to reach consensus": over the ε whose
  runs all converged, Tc varies by {tc_spread:.0%} of its mean (paper:
  {_paper_tc_spread(PAPER_TABLE1, eps_list):.0%}){f"; with ε = {', '.join(f'{e:g}' for e in slow)} "
  f"some runs did not converge within {_base(max_steps=40_000).max_steps} steps" if slow
  else ""}. {_verdict(bool(tc_spread < 0.5) and not slow)}.{SLOW_SMALL_EPS if slow else ""}
* Δ (most minus least distance travelled): the paper reports about {paper_delta:.2g} m,
  which is hard to square with a 30 m box where agents start anywhere; we measure
  {our_delta:.3g} m on average. {_verdict(False)} — we cannot reproduce the paper's Δ, and
  suspect it is defined differently there.
* Tc in steps depends on the step size, which the paper does not give; the ratio between
  rows is the comparable quantity.
"""
    return "Table 1 and figs. 13-15: the effect of ε on d_xm", md, figs


SLOW_SMALL_EPS = """ For small ε a pair that has just met sits on
  the edge of each other's priority zone: inside, each agent heads for its nearest agent
  outside; as soon as they part, each is again the other's nearest agent outside and they
  turn back. The pair chatters along |X_i − X_j| = ε (a sliding mode of the
  continuous-time dynamics, which the Euler steps follow) and the group's progress is
  slow."""


def _nanmean(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")


def _paper_tc_spread(paper: dict, keys: list) -> float:
    tcs = [paper[k][4] for k in keys]
    return (max(tcs) - min(tcs)) / float(np.mean(tcs))


# --------------------------------------------------------------------------- table 2


def table2(out_dir: Path, quick: bool, say: Callable[[str], None]):
    """L sweep, ε = 1, N = 200, 30 × 30 box."""
    L_list = [1, 5, 20, 40] if quick else list(PAPER_TABLE2)
    seeds = _seeds(quick)
    runs: dict[int, Runs] = {}
    for L in L_list:
        cfgs = [_base(n_agents=200, eps_m=1.0, L=L, seed=s) for s in seeds]
        runs[L] = Runs(f"L = {L}", _many(cfgs, say, "table2"))
    rows = _paper_rows("L", L_list, PAPER_TABLE2, runs)
    head = ["L"] + [f"{n}: paper / measured" for _, n in _COLS] + ["converged"]
    tc = np.array([np.nanmean(runs[L].values("Tc_steps")) for L in L_list])
    dmax = np.array([np.nanmean(runs[L].values("dxm_max")) for L in L_list])
    paper_tc = np.array([PAPER_TABLE2[L][4] for L in L_list], dtype=float)
    speedup = tc[0] / tc[-1]
    paper_speedup = paper_tc[0] / paper_tc[-1]
    mid = [k for k, L in enumerate(L_list) if L <= 9]
    dmax_mid_spread = (dmax[mid].max() - dmax[mid].min()) / dmax[mid].mean() if mid else np.nan

    plt = _lazy_plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    axes[0].plot(L_list, tc / tc[0], "o-", label="measured")
    axes[0].plot(L_list, paper_tc / paper_tc[0], "s--", label="paper")
    axes[0].set_xlabel("L")
    axes[0].set_ylabel("Tc / Tc(L = 1)")
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Table 2: convergence time vs L (normalised)", fontsize=9)
    axes[1].plot(L_list, dmax, "o-", label="measured")
    axes[1].plot(L_list, [PAPER_TABLE2[L][1] for L in L_list], "s--", label="paper")
    axes[1].set_xlabel("L")
    axes[1].set_ylabel("d_xm max (m)")
    axes[1].legend(fontsize=8)
    axes[1].set_title("Table 2: d_xm max vs L", fontsize=9)
    f = _save(fig, out_dir, "table2_L.png")
    md = f"""N = 200 uniform in a 30 m × 30 m box, ε = 1 m, {len(seeds)} seed(s) per L; each
cell is *paper / measured*. Tc in steps of dt = {DT_S} s.

{_table(head, rows)}

* "the rate of convergence significantly improved" with L: Tc(L = {L_list[0]}) /
  Tc(L = {L_list[-1]}) = {speedup:.3g} (paper: {paper_speedup:.3g}).
  {_verdict(speedup > 5)} on the trend{"" if abs(math.log(speedup / paper_speedup)) < 0.5
  else "; the size of the speed-up differs"}.
* "L had practically no effect on d_xm until it was set to an unrealistically high
  value": for L ≤ 9, d_xm max varies by {dmax_mid_spread:.0%} of its mean; at
  L = {L_list[-1]} it is {dmax[-1]:.3g} m against {dmax[0]:.3g} m at L = {L_list[0]}.
  {_verdict(bool(dmax_mid_spread < 0.5) and bool(dmax[-1] < dmax[0]))}.
"""
    return "Table 2: the effect of L", md, [f]


# --------------------------------------------------------------------------- fig 12


def fig12(out_dir: Path, quick: bool, say: Callable[[str], None]):
    """Tc against log ε, N = 100, L = 5."""
    eps_list = ([0.0, 0.01, 0.1, 1.0, 10.0] if quick else
                [0.0, 1e-3, 3e-3, 0.01, 0.02, 0.05, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0])
    seeds = _seeds(quick)
    runs = {}
    for eps in eps_list:
        cfgs = [_base(n_agents=100, eps_m=eps, L=5, seed=s) for s in seeds]
        runs[eps] = Runs(f"ε = {eps:g}", _many(cfgs, say, "fig12"))
    rows = [[f"{e:g}", f"{runs[e].converged_fraction:.0%}", _mean_sd(runs[e].values("Tc_steps"))]
            for e in eps_list]
    pos = [e for e in eps_list if e > 0]
    tc = {e: _nanmean(runs[e].values("Tc_steps")) for e in eps_list}
    settled = [e for e in pos if e >= 0.02]
    tc_settled = [tc[e] for e in settled if np.isfinite(tc[e])]
    flat = (max(tc_settled) - min(tc_settled)) / np.mean(tc_settled) if tc_settled else np.nan
    zero_fails = runs[0.0].converged_fraction < 1.0

    plt = _lazy_plt()
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.semilogx(pos, [tc[e] for e in pos], "o-", label="measured (mean over seeds)")
    ax.set_xlabel("ε (m)")
    ax.set_ylabel(f"Tc (steps of {DT_S} s)")
    ax.set_title(f"Fig. 12: Tc vs ε, N = 100, L = 5 (ε = 0: "
                 f"{runs[0.0].converged_fraction:.0%} converged)", fontsize=9)
    ax.legend(fontsize=8)
    f = _save(fig, out_dir, "fig12_tc_vs_eps.png")
    md = f"""N = 100 uniform in a 30 m × 30 m box, L = 5, {len(seeds)} seed(s) per ε.

{_table(["ε (m)", "converged", "Tc (steps)"], rows)}

* "When ε is set to zero ... no convergence took place": at ε = 0,
  {runs[0.0].converged_fraction:.0%} of seeds converged. {_verdict(zero_fails)}.
* "convergence time rapidly drops as ε increases and settles to a constant value ...
  values of ε exceeding .02 do not offer any significant improvement": for ε ≥ 0.02, Tc
  varies by {flat:.0%} of its mean. {_verdict(bool(flat < 0.5))}{"" if flat < 0.5 else
  " (for large ε every other agent is inside β, so each agent follows its farthest "
  "agents and Tc changes with that regime)"}.
"""
    return "Fig. 12: convergence time against ε", md, [f]


# --------------------------------------------------------------------------- fig 11


def fig11(out_dir: Path, quick: bool, say: Callable[[str], None]):
    """N = 2400, L = 1, ε = 1 converges near the initial centroid."""
    n = 600 if quick else 2400
    seeds = _seeds(quick)
    cfgs = [_base(n_agents=n, eps_m=1.0, L=1, seed=s, max_steps=20_000) for s in seeds]
    t0 = time.perf_counter()
    results = _many(cfgs, say, "fig11")
    wall = (time.perf_counter() - t0) / len(results)
    runs = Runs("fig11", results)
    offsets = runs.values("meeting_offset")
    r = results[0]
    plt = _lazy_plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    axes[0].scatter(r.initial_m[:, 0], r.initial_m[:, 1], s=1)
    axes[0].set_title(f"start: {n} agents", fontsize=9)
    axes[0].set_aspect("equal")
    c0 = r.initial_m.mean(axis=0)
    for ax in axes[:2]:
        ax.plot(*c0, "r+", ms=12, label="initial centroid")
    axes[1].scatter(r.final_m[:, 0], r.final_m[:, 1], s=2)
    axes[1].set_title(f"end (step {r.steps}): diameter {r.diameter_m[-1]:.3g} m", fontsize=9)
    axes[1].set_aspect("equal")
    axes[1].legend(fontsize=8)
    t = np.arange(r.dxm_m.size) * DT_S
    axes[2].plot(t, r.dxm_m, label="d_xm")
    axes[2].plot(t, r.diameter_m, label="diameter")
    axes[2].set_yscale("log")
    axes[2].set_xlabel("t (s)")
    axes[2].set_ylabel("m")
    axes[2].legend(fontsize=8)
    axes[2].set_title("Fig. 11: d_xm and diameter vs time, L = 1, ε = 1", fontsize=9)
    f = _save(fig, out_dir, "fig11_2400.png")
    conv = runs.converged_fraction
    table = _table(["quantity", "paper", "measured"], [
        ["converged", "yes", f"{conv:.0%} of seeds"],
        ["Tc (steps)", "—", _mean_sd(runs.values("Tc_steps"))],
        ["d_xm initial / max (m)", "—",
         f"{_mean_sd(runs.values('dxm_initial'))} / {_mean_sd(runs.values('dxm_max'))}"],
        ["meeting point offset from the initial centroid (m)", '"close to the average"',
         _mean_sd(offsets)],
        ["offset / box side", "—", _mean_sd(offsets / BOX_M)],
    ])
    md = f"""N = {n}{" (reduced from 2400 for --quick)" if quick else ""} uniform in a
30 m × 30 m box, L = 1, ε = 1 m, {len(seeds)} seed(s); {wall:.1f} s of wall time per run
on this machine.

{table}

* "the agents converged to a point that is close to the average of the initial
  configurations": the meeting point lies {np.nanmean(offsets):.3g} m
  ({np.nanmean(offsets) / BOX_M:.1%} of the box side) from the initial centroid.
  {_verdict(conv == 1.0 and np.nanmean(offsets) < 0.1 * BOX_M)}. (Eq. 4 with L = 1 is not
  an averaging protocol: the centroid is not conserved, so "close" is the most one
  can expect.)
"""
    return "Fig. 11: 2400 agents, one neighbour each", md, [f]


# --------------------------------------------------------------------------- driver


@dataclass(frozen=True)
class Experiment:
    key: str
    title: str
    run: Callable[[Path, bool, Callable[[str], None]], tuple[str, str, list[Path]]]


def _sec5_adapter(exp) -> Experiment:
    def run(out_dir: Path, quick: bool, say: Callable[[str], None]):
        sec = exp.run(out_dir, quick, say)
        return sec.title, sec.markdown, list(sec.figures)

    return Experiment(exp.key, exp.title, run)


def experiments() -> dict[str, Experiment]:
    """Every experiment, in report order: sections II-III, then section V."""
    own = {
        "fig1": Experiment("fig1", "Fig. 1", fig1),
        "table1": Experiment("table1", "Table 1, figs. 13-15", table1),
        "table2": Experiment("table2", "Table 2", table2),
        "fig12": Experiment("fig12", "Fig. 12", fig12),
        "fig11": Experiment("fig11", "Fig. 11", fig11),
    }
    own.update({k: _sec5_adapter(e) for k, e in _sec5().EXPERIMENTS.items()})
    return own


EXPERIMENTS = experiments


def write_report(names: Iterable[str], out_dir: Path, quick: bool,
                 progress: bool = True, rrd: Path | None = None) -> Path:
    """Run the named experiments and write ``out_dir/report.md``; return its path.

    With ``rrd``, every run that keeps its trajectory (the figures' runs) is also written
    as a Rerun recording ``<rrd stem>.<experiment>-<k>.rrd`` beside ``rrd``.
    """
    token = _RRD.set(_RrdTarget(rrd) if rrd is not None else None)
    try:
        return _write_report(names, out_dir, quick, progress)
    finally:
        target = _RRD.get()
        _RRD.reset(token)
        if target is not None:
            for p in target.written:
                print(f"recording: {p}  (open it with: rerun {p})", file=sys.stderr)


def _write_report(names: Iterable[str], out_dir: Path, quick: bool,
                  progress: bool = True) -> Path:
    from tqdm import tqdm

    all_exps = experiments()
    names = list(names)
    out_dir.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=len(names), desc="rdv paper", unit="exp", file=sys.stderr,
               disable=not progress, leave=False)

    def say(msg: str) -> None:
        bar.set_postfix_str(msg[:70], refresh=True)

    parts, timings = [], []
    t_all = time.perf_counter()
    try:
        for name in names:
            t0 = time.perf_counter()
            title, md, figs = all_exps[name].run(out_dir, quick, say)
            timings.append((name, time.perf_counter() - t0))
            parts.append(f"## {title}\n\n{md.strip()}\n")
            parts += [f"![{p.stem}]({_rel(p, out_dir)})\n" for p in figs]
            bar.update(1)
    finally:
        bar.close()
    total = time.perf_counter() - t_all
    title = "Nearest Neighbor-based Rendezvous for Sparsely Connected Mobile Agents"
    header = f"""# Reproducing "{title}"

Generated by `rdv paper {" ".join(names)} --out {out_dir}{" --quick" if quick else ""}`
{"(**quick mode**: fewer seeds and parameter values, smaller swarms; run without --quick "
 "for the full version)" if quick else "(full run)"}.

Every number here was measured by this software in this run; the paper's values sit
beside them. Where they disagree the text says so.

**Machine:** {platform.platform()}, {os.cpu_count()} logical CPUs, Python
{platform.python_version()}, numpy {np.__version__}. Wall time: {total:.0f} s
({", ".join(f"{n} {t:.0f} s" for n, t in timings)}).

**Choices the paper leaves open (sections II-III):** explicit Euler, dt = {DT_S} s (the
paper's "time steps" have no stated size); gain a_ij = 1 1/s; uniform start in a
{BOX_M:g} m × {BOX_M:g} m box from numpy default_rng(seed); converged when the diameter
is ≤ δ = {DELTA_M} m; a run whose diameter stops shrinking for 20 s of sim time is
stopped as not converged. ε = 0 means no priority zone (eq. 2).
"""
    path = out_dir / "report.md"
    path.write_text(header + "\n" + "\n".join(parts))
    return path


def _rel(path: Path, base: Path) -> Path:
    return path.relative_to(base) if path.is_relative_to(base) else path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("names", nargs="*", metavar="NAME",
                   help="experiments to run (default: all); one of: "
                        "fig1 table1 table2 fig12 fig11 and the section V ones")
    p.add_argument("--out", type=Path, default=Path("out/paper"), metavar="DIR")
    p.add_argument("--quick", action="store_true",
                   help="a reduced version of everything (under a minute)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--list", action="store_true", help="list the experiments and exit")
    p.add_argument("--rrd", type=Path, default=None, metavar="FILE.rrd",
                   help="also write the runs behind the figures as Rerun recordings, "
                        "FILE.<experiment>-<k>.rrd")


def main(args: argparse.Namespace) -> int:
    exps = experiments()
    if args.list:
        for k, e in exps.items():
            print(f"{k:10s} {e.title}")
        return 0
    unknown = [n for n in args.names if n not in exps]
    if unknown:
        raise ConfigError("NAME", f"unknown experiment(s) {', '.join(unknown)}; "
                          f"choose from {', '.join(exps)}")
    names = args.names or list(exps)
    if args.rrd is not None and args.rrd.suffix != ".rrd":
        raise ConfigError("--rrd", f"the recording file must end in .rrd, got {args.rrd}")
    path = write_report(names, args.out, args.quick, progress=not args.no_progress,
                        rrd=args.rrd)
    print(f"report: {path}")
    return 0

