"""Sections II-III of the paper, single integrators: Fig. 1, table 1 (with figs. 13-15),
table 2, Fig. 12 and Fig. 11, re-run and measured.

The choices the paper leaves open are the same for every experiment here and stated in
the report's header (:data:`CHOICES`). Why these: with dt·Σa ≤ 1 (up to L = 50 at a = 1)
each Euler update is a convex combination, so the convex hull never grows and the first
time the diameter reaches δ is Tc of eq. 26; the 30 m box is table 1's (the paper names
no other).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rdv.paper.framework import (
    Context,
    Experiment,
    Section,
    Settings,
    label_axes,
    mean_sd,
    table,
    verdict,
)
from rdv.sim.core import SimConfig, SimResult

__all__ = ["CHOICES", "EXPERIMENTS"]


DT_S = 0.02
DELTA_M = 0.1
BOX_M = 30.0


CHOICES = f"""\
**Choices the paper leaves open (sections II-III):** explicit Euler, dt = {DT_S} s (the
paper's "time steps" have no stated size); gain a_ij = 1 1/s; uniform start in a
{BOX_M:g} m × {BOX_M:g} m box from numpy default_rng(seed); converged when the diameter
is ≤ δ = {DELTA_M} m; a run whose diameter stops shrinking for 20 s of sim time is
stopped as not converged. ε = 0 means no priority zone (eq. 2)."""


def _config(**kw) -> SimConfig:
    """A single-integrator run with this section's choices."""
    cfg = dict(box_m=BOX_M, gain=1.0, dt_s=DT_S, delta_m=DELTA_M, integrator="euler",
               stall_window_s=20.0, max_steps=15_000)
    cfg.update(kw)
    return SimConfig(**cfg)


@dataclass(frozen=True)
class Runs:
    """Results of one configuration over several seeds."""

    results: tuple[SimResult, ...]

    @classmethod
    def over_seeds(cls, ctx: Context, **kw) -> Runs:
        return cls(tuple(ctx.run_all([_config(seed=s, **kw) for s in ctx.seeds])))

    def values(self, key: str) -> np.ndarray:
        return np.array([np.nan if r.summary()[key] is None else r.summary()[key]
                         for r in self.results], dtype=float)

    @property
    def converged_fraction(self) -> float:
        return float(np.mean([r.converged for r in self.results]))


def _nanmean(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")


def fig1(ctx: Context) -> Section:
    """Conventional protocol (ε = 0), N = 50: fraction of seeds converging for each L."""
    Ls, n_seeds, L_paper = ctx.settings.Ls, len(ctx.seeds), ctx.paper["L_needed"]
    runs = {L: Runs.over_seeds(ctx, n_agents=50, eps_m=0.0, L=L) for L in Ls}
    rows = []
    for L in Ls:
        tc = runs[L].values("Tc_steps")
        rows.append([str(L), "no" if L < L_paper else "yes",
                     f"{runs[L].converged_fraction:.0%} of {n_seeds}",
                     mean_sd(tc) if np.isfinite(tc).any() else "—"])
    all_conv = [L for L in Ls if runs[L].converged_fraction == 1.0]
    some_fail = [L for L in Ls if runs[L].converged_fraction < 1.0]
    L_need = min((L for L in all_conv if all(L2 not in some_fail for L2 in Ls if L2 >= L)),
                 default=None)
    fig, ax = ctx.subplots(1, 1, (6, 3.4))
    ax.bar(Ls, [runs[L].converged_fraction for L in Ls], color="tab:blue", label="measured")
    ax.axvline(L_paper - 0.5, color="tab:red", ls="--", label=f"paper: L ≥ {L_paper} needed")
    label_axes(ax, "Fig. 1: conventional protocol (ε = 0), N = 50", x="L (neighbours)",
               y=f"fraction of {n_seeds} seeds converged", legend=8, xticks=Ls)
    f = ctx.save(fig, "fig1_conventional.png")
    ok = L_need == L_paper
    md = f"""N = 50, ε = 0 (eq. 2, no priority zone), {n_seeds} seeds per L, at most
{_config().max_steps} steps. Paper: "each agent has to communicate with at least 20% of the
group (L = {L_paper}) in order for an agreement to be reached".

{table(["L", "paper: converges", "measured: converged", "Tc (steps), converged runs"], rows)}

Smallest L from which every seed converged (for it and every larger L tested):
**{L_need if L_need is not None else f"none up to L = {Ls[-1]}"}**; paper: {L_paper}.
{verdict(ok)}{"" if ok else " on the threshold"}. The qualitative claim, that the
conventional protocol fails for small L and needs a large fraction of the swarm as
neighbours, {"holds" if runs[Ls[0]].converged_fraction == 0 else "does not hold"} here:
with L = 1 {runs[Ls[0]].converged_fraction:.0%} of seeds converge (the swarm splits into
groups that each converge to their own point and never meet).
"""
    return Section(md, (f,))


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


def _paper_table(key_head: str, keys: Sequence, paper: dict, runs: dict) -> str:
    """One row per swept value: each of _COLS as *paper / measured*, then converged."""
    rows = []
    for k in keys:
        row = [f"{k:g}"]
        for c, (key, _) in enumerate(_COLS):
            row.append(f"{paper[k][c]:g} / {mean_sd(runs[k].values(key))}")
        row.append(f"{runs[k].converged_fraction:.0%}")
        rows.append(row)
    return table([key_head] + [f"{n}: paper / measured" for _, n in _COLS] + ["converged"],
                 rows)


def _tc_spread(tcs: Sequence[float]) -> float:
    return (max(tcs) - min(tcs)) / float(np.mean(tcs))


SLOW_SMALL_EPS = """ For small ε a pair that has just met sits on
  the edge of each other's priority zone: inside, each agent heads for its nearest agent
  outside; as soon as they part, each is again the other's nearest agent outside and they
  turn back. The pair chatters along |X_i − X_j| = ε (a sliding mode of the
  continuous-time dynamics, which the Euler steps follow) and the group's progress is
  slow."""


def table1(ctx: Context) -> Section:
    """ε sweep, N = 200, 30 × 30 box, L = 1; figs. 13-15 from the same runs."""
    eps_list, paper = ctx.settings.eps_m, ctx.paper["rows"]
    runs = {eps: Runs(tuple(ctx.run_all([
        _config(n_agents=200, eps_m=eps, L=1, seed=s, max_steps=40_000,
                record_every=1 if (s == 0 and eps == 1.0) else 0) for s in ctx.seeds])))
        for eps in eps_list}

    # Claims of section III about table 1, checked on the measurements.
    dmax = {e: np.nanmean(runs[e].values("dxm_max")) for e in eps_list}
    d0 = {e: np.nanmean(runs[e].values("dxm_initial")) for e in eps_list}
    tc = {e: _nanmean(runs[e].values("Tc_steps")) for e in eps_list}
    tc_ok = [v for v in tc.values() if np.isfinite(v)]
    slow = [e for e in eps_list if runs[e].converged_fraction < 1.0]
    low = [e for e in eps_list if e <= 1.5]
    growth_low = min(dmax[e] / d0[e] for e in low) if low else float("nan")
    high = [e for e in eps_list if e >= 3.0]
    bounded = all(np.nanmax(runs[e].values("dxm_max")) < 2 * e for e in high)
    tc_spread = _tc_spread(tc_ok) if tc_ok else float("nan")
    paper_tc_spread = _tc_spread([paper[e][4] for e in eps_list])
    paper_delta = np.mean([paper[e][3] for e in eps_list])
    our_delta = np.nanmean([np.nanmean(runs[e].values("Delta")) for e in eps_list])

    fig, axes = ctx.subplots(1, 2, (10, 3.4), sharey=False)
    for ax, eps, name in zip(axes, (1.0, 3.0), ("13", "14"), strict=True):
        if eps in runs:
            r = runs[eps].results[0]
            t = np.arange(r.dxm_m.size) * r.config.dt_s
            ax.plot(t, r.dxm_m, lw=1)
            ax.axhline(2 * eps, color="tab:red", ls="--", lw=0.8, label="2ε (eq. 25)")
            label_axes(ax, f"Fig. {name}: d_xm vs time, ε = {eps:g}, N = 200, L = 1",
                       x="t (s)", y="d_xm (m)", legend=8)
    figs = [ctx.save(fig, "fig13_14_dxm.png")]
    if 1.0 in runs:
        r = runs[1.0].results[0]
        t = r.trajectory_steps * r.config.dt_s
        fig, ax = ctx.subplots(1, 1, (6, 3.2))
        ax.plot(t, r.trajectory_m[:, 0, 0], label="x")
        ax.plot(t, r.trajectory_m[:, 0, 1], label="y")
        label_axes(ax, "Fig. 15: x and y of agent 1, N = 200, L = 1, ε = 1", x="t (s)",
                   y="position (m)", legend=8)
        figs.append(ctx.save(fig, "fig15_agent1.png"))

    md = f"""N = 200 uniform in a 30 m × 30 m box, L = 1, {len(ctx.seeds)} seed(s) per ε; each
cell is *paper / measured* (mean ± sample s.d. over seeds). Tc in steps of dt = {DT_S} s.

{_paper_table("ε (m)", eps_list, paper, runs)}

Claims in the text, checked on these runs:

* "a considerable growth in d_xm for low values of ε": for ε ≤ 1.5, d_xm max is at least
  {growth_low:.2g}× its initial value. {verdict(growth_low > 1.5)}.
* "At ε = 3 condition 25 is satisfied ... d_xm for ε ≥ 3 [stays] less than 2ε": every run
  with ε ≥ 3 kept d_xm < 2ε: {verdict(bounded)} ({", ".join(f"ε = {e:g}: max "
  f"{np.nanmax(runs[e].values('dxm_max')):.3g} m" for e in high) or "no ε ≥ 3 run"}).
* "The changes in ε has minimal effect on the time to reach consensus": over the ε whose
  runs all converged, Tc varies by {tc_spread:.0%} of its mean (paper:
  {paper_tc_spread:.0%}){f"; with ε = {', '.join(f'{e:g}' for e in slow)} "
  f"some runs did not converge within {_config(max_steps=40_000).max_steps} steps" if slow
  else ""}. {verdict(bool(tc_spread < 0.5) and not slow)}.{SLOW_SMALL_EPS if slow else ""}
* Δ (most minus least distance travelled): the paper reports about {paper_delta:.2g} m,
  which is hard to square with a 30 m box where agents start anywhere; we measure
  {our_delta:.3g} m on average. {verdict(False)} — we cannot reproduce the paper's Δ, and
  suspect it is defined differently there.
* Tc in steps depends on the step size, which the paper does not give; the ratio between
  rows is the comparable quantity.
"""
    return Section(md, tuple(figs))


def table2(ctx: Context) -> Section:
    """L sweep, ε = 1, N = 200, 30 × 30 box."""
    L_list, paper = ctx.settings.Ls, ctx.paper["rows"]
    runs = {L: Runs.over_seeds(ctx, n_agents=200, eps_m=1.0, L=L) for L in L_list}
    tc = np.array([np.nanmean(runs[L].values("Tc_steps")) for L in L_list])
    dmax = np.array([np.nanmean(runs[L].values("dxm_max")) for L in L_list])
    paper_tc = np.array([paper[L][4] for L in L_list], dtype=float)
    speedup = tc[0] / tc[-1]
    paper_speedup = paper_tc[0] / paper_tc[-1]
    mid = [k for k, L in enumerate(L_list) if L <= 9]
    dmax_mid_spread = (dmax[mid].max() - dmax[mid].min()) / dmax[mid].mean() if mid else np.nan

    fig, axes = ctx.subplots(1, 2, (10, 3.4))
    axes[0].plot(L_list, tc / tc[0], "o-", label="measured")
    axes[0].plot(L_list, paper_tc / paper_tc[0], "s--", label="paper")
    label_axes(axes[0], "Table 2: convergence time vs L (normalised)", x="L",
               y="Tc / Tc(L = 1)", legend=8, yscale="log")
    axes[1].plot(L_list, dmax, "o-", label="measured")
    axes[1].plot(L_list, [paper[L][1] for L in L_list], "s--", label="paper")
    label_axes(axes[1], "Table 2: d_xm max vs L", x="L", y="d_xm max (m)", legend=8)
    f = ctx.save(fig, "table2_L.png")
    md = f"""N = 200 uniform in a 30 m × 30 m box, ε = 1 m, {len(ctx.seeds)} seed(s) per L; each
cell is *paper / measured*. Tc in steps of dt = {DT_S} s.

{_paper_table("L", L_list, paper, runs)}

* "the rate of convergence significantly improved" with L: Tc(L = {L_list[0]}) /
  Tc(L = {L_list[-1]}) = {speedup:.3g} (paper: {paper_speedup:.3g}).
  {verdict(speedup > 5)} on the trend{"" if abs(math.log(speedup / paper_speedup)) < 0.5
  else "; the size of the speed-up differs"}.
* "L had practically no effect on d_xm until it was set to an unrealistically high
  value": for L ≤ 9, d_xm max varies by {dmax_mid_spread:.0%} of its mean; at
  L = {L_list[-1]} it is {dmax[-1]:.3g} m against {dmax[0]:.3g} m at L = {L_list[0]}.
  {verdict(bool(dmax_mid_spread < 0.5) and bool(dmax[-1] < dmax[0]))}.
"""
    return Section(md, (f,))


def fig12(ctx: Context) -> Section:
    """Tc against log ε, N = 100, L = 5."""
    eps_list, eps_settled = ctx.settings.eps_m, ctx.paper["eps_settled_m"]
    runs = {eps: Runs.over_seeds(ctx, n_agents=100, eps_m=eps, L=5) for eps in eps_list}
    rows = [[f"{e:g}", f"{runs[e].converged_fraction:.0%}", mean_sd(runs[e].values("Tc_steps"))]
            for e in eps_list]
    pos = [e for e in eps_list if e > 0]
    tc = {e: _nanmean(runs[e].values("Tc_steps")) for e in eps_list}
    tc_settled = [tc[e] for e in pos if e >= eps_settled and np.isfinite(tc[e])]
    flat = _tc_spread(tc_settled) if tc_settled else np.nan
    zero_fails = runs[0.0].converged_fraction < 1.0

    fig, ax = ctx.subplots(1, 1, (6, 3.4))
    ax.semilogx(pos, [tc[e] for e in pos], "o-", label="measured (mean over seeds)")
    label_axes(ax, f"Fig. 12: Tc vs ε, N = 100, L = 5 (ε = 0: "
               f"{runs[0.0].converged_fraction:.0%} converged)", x="ε (m)",
               y=f"Tc (steps of {DT_S} s)", legend=8)
    f = ctx.save(fig, "fig12_tc_vs_eps.png")
    md = f"""N = 100 uniform in a 30 m × 30 m box, L = 5, {len(ctx.seeds)} seed(s) per ε.

{table(["ε (m)", "converged", "Tc (steps)"], rows)}

* "When ε is set to zero ... no convergence took place": at ε = 0,
  {runs[0.0].converged_fraction:.0%} of seeds converged. {verdict(zero_fails)}.
* "convergence time rapidly drops as ε increases and settles to a constant value ...
  values of ε exceeding .02 do not offer any significant improvement": for ε ≥ {eps_settled:g}, Tc
  varies by {flat:.0%} of its mean. {verdict(bool(flat < 0.5))}{"" if flat < 0.5 else
  " (for large ε every other agent is inside β, so each agent follows its farthest "
  "agents and Tc changes with that regime)"}.
"""
    return Section(md, (f,))


def fig11(ctx: Context) -> Section:
    """N = 2400 (fewer with --quick), L = 1, ε = 1 converges near the initial centroid."""
    n = ctx.settings.n_agents
    t0 = time.perf_counter()
    runs = Runs.over_seeds(ctx, n_agents=n, eps_m=1.0, L=1, max_steps=20_000)
    wall = (time.perf_counter() - t0) / len(runs.results)
    offsets = runs.values("meeting_offset")
    r = runs.results[0]
    fig, axes = ctx.subplots(1, 3, (13, 4))
    axes[0].scatter(r.initial_m[:, 0], r.initial_m[:, 1], s=1)
    label_axes(axes[0], f"start: {n} agents", aspect="equal")
    c0 = r.initial_m.mean(axis=0)
    for ax in axes[:2]:
        ax.plot(*c0, "r+", ms=12, label="initial centroid")
    axes[1].scatter(r.final_m[:, 0], r.final_m[:, 1], s=2)
    label_axes(axes[1], f"end (step {r.steps}): diameter {r.diameter_m[-1]:.3g} m",
               legend=8, aspect="equal")
    t = np.arange(r.dxm_m.size) * DT_S
    axes[2].plot(t, r.dxm_m, label="d_xm")
    axes[2].plot(t, r.diameter_m, label="diameter")
    label_axes(axes[2], "Fig. 11: d_xm and diameter vs time, L = 1, ε = 1", x="t (s)",
               y="m", legend=8, yscale="log")
    f = ctx.save(fig, "fig11_2400.png")
    conv = runs.converged_fraction
    rows = [
        ["converged", "yes", f"{conv:.0%} of seeds"],
        ["Tc (steps)", "—", mean_sd(runs.values("Tc_steps"))],
        ["d_xm initial / max (m)", "—",
         f"{mean_sd(runs.values('dxm_initial'))} / {mean_sd(runs.values('dxm_max'))}"],
        ["meeting point offset from the initial centroid (m)", ctx.paper["meeting_point"],
         mean_sd(offsets)],
        ["offset / box side", "—", mean_sd(offsets / BOX_M)],
    ]
    N_paper = ctx.paper["n_agents"]
    md = f"""N = {n}{f" (reduced from {N_paper} for --quick)" if n != N_paper else ""} uniform in a
30 m × 30 m box, L = 1, ε = 1 m, {len(ctx.seeds)} seed(s); {wall:.1f} s of wall time per run
on this machine.

{table(["quantity", "paper", "measured"], rows)}

* "the agents converged to a point that is close to the average of the initial
  configurations": the meeting point lies {np.nanmean(offsets):.3g} m
  ({np.nanmean(offsets) / BOX_M:.1%} of the box side) from the initial centroid.
  {verdict(conv == 1.0 and np.nanmean(offsets) < 0.1 * BOX_M)}. (Eq. 4 with L = 1 is not
  an averaging protocol: the centroid is not conserved, so "close" is the most one
  can expect.)
"""
    return Section(md, (f,))


EXPERIMENTS = (
    Experiment("fig1", "Fig. 1: the conventional protocol needs many neighbours", fig1,
               quick=Settings(seeds=2, Ls=[1, 4, 8, 12]),
               # L = 1..12 as in the paper, and a few larger L to find where it converges.
               full=Settings(seeds=10, Ls=[*range(1, 13), 16, 20, 25, 30]),
               paper={"L_needed": 10}),
    Experiment("table1", "Table 1 and figs. 13-15: the effect of ε on d_xm", table1,
               quick=Settings(eps_m=[1.0, 3.0]), full=Settings(seeds=5, eps_m=list(PAPER_TABLE1)),
               paper={"rows": PAPER_TABLE1}),
    Experiment("table2", "Table 2: the effect of L", table2,
               quick=Settings(Ls=[1, 5, 20, 40]), full=Settings(seeds=5, Ls=list(PAPER_TABLE2)),
               paper={"rows": PAPER_TABLE2}),
    Experiment("fig12", "Fig. 12: convergence time against ε", fig12,
               quick=Settings(eps_m=[0.0, 0.01, 0.1, 1.0, 10.0]),
               full=Settings(seeds=5, eps_m=[0.0, 1e-3, 3e-3, 0.01, 0.02, 0.05, 0.1, 0.3, 1.0,
                                             3.0, 10.0, 30.0, 100.0]),
               paper={"eps_settled_m": 0.02}),
    Experiment("fig11", "Fig. 11: 2400 agents, one neighbour each", fig11,
               quick=Settings(n_agents=600), full=Settings(seeds=5, n_agents=2400),
               paper={"n_agents": 2400, "meeting_point": '"close to the average"'}),
)
