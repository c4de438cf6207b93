"""Section V of the paper, dynamical agents: Figs. 20-43, re-run and measured. The
parameters the paper gives are used as given; the ones it does not give are chosen once.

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
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rdv.math.dynamics import CarParams
from rdv.paper.framework import (
    Context,
    Experiment,
    Section,
    Settings,
    fmt,
    label_axes,
    path_deviation_m,
    plot_controls,
    plot_diameter,
    plot_paths,
    table,
)
from rdv.sim.core import SimConfig, SimResult

__all__ = ["EXPERIMENTS"]

# Five agents (metres). Drawn once from default_rng(3) in [0, 20]² and written out, so the
# experiments do not depend on the generator's stream.
START_5 = np.array([[1.72, 4.16], [15.23, 3.32], [17.20, 13.86], [8.89, 17.74], [2.14, 9.78]])
DRIFT = ((0.0, 1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, 0.0), (0.0, -1.0))   # paper, fd_i
DT_S = 0.005                   # the same in both modes: see the module docstring


def _config(t_max_s: float, **kw) -> SimConfig:
    """Five NADF double integrators (Kd = 150, b = 2) on the Fig. 19 graph, for t_max_s."""
    cfg = dict(dynamics="double_integrator", graph="cycle", b=2.0, Kd=150.0, gain=1.0,
               eps_m=1.0, L=1, dt_s=DT_S, delta_m=0.1, hold_s=2.0,
               max_steps=round(t_max_s / DT_S), stall_window_s=30.0,
               record_every=max(1, round(0.05 / DT_S)), dxm_every_s=0.5)
    cfg.update(kw)
    return SimConfig(**cfg)


def _outcome(r: SimResult) -> str:
    if r.converged:
        return "yes"
    if r.diverged:
        return "no (diverged)"
    if r.stalled:
        return "no (stalled)"
    return f"no (within {r.steps * r.config.dt_s:.0f} s)"


def _row(label: str, r: SimResult, paper: str, extra: list[str] | None = None) -> list[str]:
    s = r.summary()
    return [label, _outcome(r), fmt(r.Tc_time_s), fmt(s.get("max_control_effort")),
            fmt(s["diameter_max"]), fmt(s["diameter_final"]), *(extra or []), paper]


def _outcomes(rows: list[list[str]], extra_cols: list[str] | None = None) -> str:
    """The table of :func:`_row` rows: outcome, Tc, effort and sizes, then the paper."""
    return table(["run", "converged", "Tc (s)", "largest control effort",
                  "largest inter-agent distance (m)", "final diameter (m)",
                  *(extra_cols or []), "paper"], rows)


def _setup_text(cfg: SimConfig) -> str:
    return (f"Setup: five agents at fixed starts in a 20 m square, gain a = {cfg.gain:g} 1/s, "
            f"dt = control period = {cfg.dt_s * 1e3:g} ms, δ = {cfg.delta_m:g} m held for "
            f"{cfg.hold_time_s:g} s, at most {cfg.max_steps * cfg.dt_s:.0f} s.")


def fig20_24(ctx: Context) -> Section:
    base, paper = _config(ctx.settings.t_max_s), ctx.paper
    si, small_b, nadf, kd0, nadf_small_b = ctx.run_all([
        replace(base, dynamics="single_integrator", hold_s=0.0),
        replace(base, b=0.5, Kd=0.0, stall_window_s=0.0),
        replace(base, b=2.0, Kd=150.0),
        replace(base, b=2.0, Kd=0.0),
        replace(base, b=0.5, Kd=150.0)], START_5)

    fig, axes = ctx.subplots(2, 2, (9, 8.5))
    plot_paths(axes[0, 0], si, "Fig. 20: single integrators, Fig. 19 graph")
    plot_paths(axes[0, 1], small_b, "Fig. 21: double integrators, plain damping b = 0.5")
    plot_paths(axes[1, 0], nadf, "Fig. 22: NADF, Kd = 150, b = 2 (grey: single integr.)",
               ref=si)
    plot_paths(axes[1, 1], kd0, "Fig. 24: Kd = 0, b = 2 (grey: single integrators)", ref=si)
    f1 = ctx.save(fig, "fig20_24_trajectories.png")

    fig, axes = ctx.subplots(1, 2, (10, 3.8))
    plot_controls(axes[0], nadf, 0, "Fig. 23: control signal of agent 1, NADF (m/s²)")
    plot_diameter(axes[1], [("single", si), ("plain b = 0.5", small_b), ("NADF b = 2", nadf),
                            ("Kd = 0, b = 2", kd0), ("NADF b = 0.5", nadf_small_b)],
                  "largest inter-agent distance")
    axes[1].set_ylim(1e-2, 1e3)
    f2 = ctx.save(fig, "fig23_controls_and_distance.png")

    dev = {k: path_deviation_m(r, si) for k, r in (("nadf", nadf), ("kd0", kd0),
                                                   ("nadf_small_b", nadf_small_b))}
    rows = [
        _row("single integrators (Fig. 20)", si, paper["single"], ["—"]),
        _row("double, plain damping b = 0.5 (Fig. 21)", small_b, paper["plain"], ["—"]),
        _row("double, NADF Kd = 150, b = 2 (Fig. 22-23)", nadf, paper["nadf"],
             [fmt(dev["nadf"])]),
        _row("double, Kd = 0, b = 2 (Fig. 24)", kd0, paper["kd0"], [fmt(dev["kd0"])]),
        _row("double, NADF Kd = 150, b = 0.5 (not in paper)", nadf_small_b,
             paper["nadf_small_b"], [fmt(dev["nadf_small_b"])]),
    ]
    b_star = math.sqrt(1 + math.cos(2 * math.pi / 5))
    ratio = nadf.Tc_time_s / si.Tc_time_s if nadf.Tc_time_s and si.Tc_time_s else None
    md = f"""{_setup_text(base)} The Fig. 19 graph: agent i follows agent i+1 mod 5.

{_outcomes(rows, ["largest path deviation from Fig. 20 (m)"])}

* **Plain damping.** On this directed 5-cycle the linear system Ẍ = (P − I)X − bẊ is
  stable only for b > √(1 + cos 72°) = {b_star:.3f} (the slowest cycle mode
  μ = e^(2πi/5) − 1 needs b² > (Im μ)²/(−Re μ)); b = 0.5 grows without bound
  (stopped once the diameter exceeded 1000× its start), as in Fig. 21.
* **NADF, Kd = 150, b = 2** converges and its paths stay within
  {fmt(dev['nadf'])} m of the single-integrator paths (Kd = 0: {fmt(dev['kd0'])} m), so
  Fig. 22's claim holds. The *rate* does not: along the guidance NADF leaves only b, so
  the steady speed is |Uc|/b — half the single-integrator speed at b = 2 — and Tc is
  {fmt(ratio)}× the single-integrator Tc. The paper's "convergence rate is also
  unaffected" holds only in the sense that Kd does not slow it further.
* **Eq. 35 sign.** These results use Φ(−Ucᵀ Ẋ) (motion along Uc free). With the printed
  Φ(Ucᵀ Ẋ) and Kd = 150, motion along the guidance would be damped by b + Kd = 152 and
  the agents would crawl at |Uc|/152: nothing like Fig. 22.
* Control effort of the NADF run (Fig. 23): largest {fmt(float(nadf.effort_m.max()))}
  at t = {fmt(float(nadf.time_s[int(np.argmax(nadf.effort_m))]))} s (at t = 0,
  Ud = Uc while Ẋ = 0); after the first 2 s it never exceeds
  {fmt(float(nadf.effort_m[round(2 / base.dt_s):].max()))}.
* **Prop. 6's proof.** Eq. 42's first line uses V̇ = −Gᵀ Ḣ, i.e. G = −∇V. That holds
  for a symmetric graph (V = ½ Σ_edges |X_i − X_j|²; the unit tests check eq. 42 along a
  run on one), but not for the directed Fig. 19 cycle, whose converse-Lyapunov V is not
  a potential of G; so the proof does not cover this experiment as written. The runs
  converge nonetheless.
* NADF with b = 0.5 also converges (Prop. 6 says any b > 0), while plain damping with
  the same b diverges: the anisotropic term, not b, is what stabilises the group. It
  pays in effort: {fmt(float(nadf_small_b.effort_m.max()))} m/s² at most, because the
  weakly damped agents reach higher speeds and NADF brakes them with Kd·|Ẋ⊥| when their
  guidance turns.
"""
    return Section(md, (f1, f2))


def fig25(ctx: Context) -> Section:
    base, paper = _config(ctx.settings.t_max_s), ctx.paper
    free, sat = ctx.run_all([base, replace(base, saturation=1.0)], START_5)
    fig, axes = ctx.subplots(1, 3, (13, 4))
    plot_paths(axes[0], sat, "Fig. 25: NADF with |u_k| ≤ 1 (grey: unsaturated)", ref=free)
    plot_diameter(axes[1], [("unsaturated", free), ("|u| ≤ 1", sat)],
                  "largest inter-agent distance")
    plot_controls(axes[2], sat, 0, "applied control of agent 1, saturated (m/s²)")
    f1 = ctx.save(fig, "fig25_saturation.png")
    fx, fy = free.control_max_abs
    T = free.trajectory_steps.size
    frac = float((np.abs(sat.control_trajectory) >= 1.0 - 1e-12).any(axis=2).mean())
    rows = [_row("NADF, unsaturated", free, paper["unsaturated"],
                 [f"fx {fx:.3g}, fy {fy:.3g}", "—"]),
            _row("NADF, |u_k| ≤ 1", sat, paper["saturated"],
                 ["≤ 1", f"{100 * frac:.0f}% of agent-samples"])]
    md = f"""{_setup_text(base)} Fig. 22's run with every control component clipped to ±1.

{_outcomes(rows, ["max |u| per component", "time at the limit"])}

The limit is {100 * (1 - 1 / max(fx, fy)):.0f}% below the largest unsaturated force
(the paper: "more than 80% saturation"). Saturated, the group still converges; Tc grows
from {fmt(free.Tc_time_s)} s to {fmt(sat.Tc_time_s)} s, and the paths stay within
{fmt(path_deviation_m(sat, free))} m of the unsaturated ones ({T} samples compared).
"""
    return Section(md, (f1,))


def fig26_27(ctx: Context) -> Section:
    base, paper = _config(ctx.settings.t_max_s), ctx.paper
    delays = paper["delays_s"]
    runs = list(zip(delays, ctx.run_all([replace(base, delay_s=d) for d in delays], START_5),
                    strict=True))
    fig, axes = ctx.subplots(1, 2, (10, 4.2))
    plot_paths(axes[0], runs[-1][1], "Fig. 26: NADF with a 2 s delay (grey: no delay)",
               ref=runs[0][1])
    plot_diameter(axes[1], [(f"delay {d:g} s", r) for d, r in runs],
                  "Fig. 27: largest inter-agent distance vs delay")
    f1 = ctx.save(fig, "fig26_27_delay.png")
    rows = [_row(f"NADF, delay {d:g} s", r, paper["delayed"] if d else paper["no delay"])
            for d, r in runs]
    md = f"""{_setup_text(base)} Fig. 22's run; every agent hears its neighbour's position
d seconds old (its own position is current). Before t = 0 agents hear the start positions.

{_outcomes(rows)}

All delays converge here, more slowly as the delay grows, as the paper reports. For the
linear part this is expected: with b = 2, |1 − ω² + i·b·ω| ≥ 1 for every ω, so
s² + bs + 1 = e^(−sτ)·λ_k (|λ_k| = 1) has no root on the imaginary axis for any delay τ.
"""
    return Section(md, (f1,))


def fig28_29(ctx: Context) -> Section:
    paper = ctx.paper
    base = _config(ctx.settings.t_max_s, drift=paper["drift"])
    drift, both = ctx.run_all([base, replace(base, delay_s=paper["delay_s"])], START_5)
    fig, axes = ctx.subplots(1, 3, (13, 4))
    plot_paths(axes[0], drift, "Fig. 28: NADF with drift forces")
    plot_paths(axes[1], both, "Fig. 29: drift and a 2 s delay")
    plot_diameter(axes[2], [("drift", drift), ("drift + 2 s delay", both)],
                  "largest inter-agent distance")
    f1 = ctx.save(fig, "fig28_29_drift.png")

    def late_velocity(r: SimResult) -> np.ndarray:
        return r.state_trajectory[-1, :, 2:].mean(axis=0)

    rows = [_row("NADF + drift (Fig. 28)", drift, paper["drift only"],
                 [np.array2string(late_velocity(drift), precision=3)]),
            _row("NADF + drift + 2 s delay (Fig. 29)", both, paper["drift and delay"],
                 [np.array2string(late_velocity(both), precision=3)])]
    f = np.array(paper["drift"])
    md = f"""{_setup_text(base)} Fig. 22's run with the paper's constant drift forces
f_d = {[tuple(x) for x in paper["drift"]]} (per unit mass, added after the actuator).

{_outcomes(rows, ["final group velocity (m/s)"])}

**This disagrees with the paper.** The group does not meet at a point: it settles into a
rigid formation, final diameter {fmt(drift.summary()['diameter_final'])} m (without
delay) and {fmt(both.summary()['diameter_final'])} m (with), well below the start
({fmt(drift.diameter_m[0])} m) but far above δ, moving at a common velocity of only
{fmt(float(np.linalg.norm(late_velocity(drift))))} m/s (NADF damps with b + Kd every
agent whose guidance is not along that velocity). The residual spread is forced by the
model: in a steady formation every agent has the same velocity v and no acceleration, so
Uc_i − b·v − Kd·Un_i + f_i = 0. If all agents met, every Uc_i = 0, hence Un_i = v and
f_i = (b + Kd)·v for every i, which needs all drift forces equal; the paper's are not
(they sum to {f.sum(axis=0).tolist()}). A proportional guidance cannot cancel unequal
constant forces without an integral term. Whether the paper's Fig. 28 hides a residual
spread of this size at its plotting scale cannot be told from the text.
"""
    return Section(md, (f1,))


def fig30(ctx: Context) -> Section:
    base = _config(ctx.settings.t_max_s, leader_speed_mps=0.2, leader_amplitude_m=2.0,
                   leader_period_s=20.0)
    paths = ("linear", "sine")
    runs = list(zip(paths, ctx.run_all([replace(base, leader_path=p) for p in paths],
                                       START_5), strict=True))
    fig, axes = ctx.subplots(1, 3, (13, 4))
    for ax, (path, r) in zip(axes[:2], runs, strict=True):
        plot_paths(ax, r, f"Fig. 30: agent 5 driven along a {path} path")
    for path, r in runs:
        axes[2].plot(r.time_s, r.tracking_error_m, label=path)
    label_axes(axes[2], x="t (s)", y="largest follower distance from agent 5 (m)", grid=True,
               legend=7)
    f1 = ctx.save(fig, "fig30_tracking.png")
    lag = 4 * base.b * base.leader_speed_mps / base.gain
    rows = []
    for path, r in runs:
        s = r.summary()
        rows.append([f"leader {path}", fmt(s["tracking_error_max_m"]),
                     fmt(s["tracking_error_late_max_m"]), fmt(s["tracking_error_final_m"]),
                     fmt(s.get("max_control_effort")), ctx.paper["tracking"]])
    md = f"""{_setup_text(base)} NADF (Kd = 150, b = 2) on the Fig. 19 graph; agent 5 is
moved directly: x = x0 + v·t (v = {base.leader_speed_mps:g} m/s), and for the sine also
y = y0 + A·sin(2πt/T) (A = {base.leader_amplitude_m:g} m, T = {base.leader_period_s:g} s).
The paper gives no speeds; "converged" is not the criterion here, tracking is.

{table(["run", "largest follower distance (m)", "same, second half (m)", "final (m)",
        "largest control effort", "paper"], rows)}

The followers track with a steady lag. For the linear path it is predictable: at a common
velocity v along the guidance NADF adds nothing, so each link carries Uc = b·v, i.e. a
gap of b·v/a, and agent 1, four links from the leader, trails by 4·b·v/a = {lag:.3g} m
(measured: {fmt(runs[0][1].summary()['tracking_error_final_m'])} m). With b = 2 that
is twice the single-integrator lag.
"""
    return Section(md, (f1,))


def fig31_35(ctx: Context) -> Section:
    base, paper = _config(ctx.settings.t_max_s, graph=None, eps_m=1.0, L=1), ctx.paper
    si, di, sat = ctx.run_all([replace(base, dynamics="single_integrator", hold_s=0.0), base,
                               replace(base, saturation=1.0)], START_5)
    fig, axes = ctx.subplots(2, 3, (13, 8))
    plot_paths(axes[0, 0], si, "Fig. 31: single integrators, protocol (ε = 1 m, L = 1)")
    plot_paths(axes[0, 1], di, "Fig. 32: NADF double integrators (grey: Fig. 31)", ref=si)
    plot_paths(axes[0, 2], sat, "Fig. 34: same with |u_k| ≤ 1 (grey: Fig. 31)", ref=si)
    plot_controls(axes[1, 0], di, 4, "Fig. 33: control signals of agent 5 (m/s²)")
    plot_controls(axes[1, 1], sat, 4, "Fig. 35: agent 5, saturated (m/s²)")
    plot_diameter(axes[1, 2], [("single", si), ("NADF", di), ("NADF, |u| ≤ 1", sat)],
                  "largest inter-agent distance")
    f1 = ctx.save(fig, "fig31_35_protocol.png")
    rows = [_row("single integrators (Fig. 31)", si, paper["single"], ["—"]),
            _row("NADF Kd = 150, b = 2 (Fig. 32-33)", di, paper["nadf"],
                 [fmt(path_deviation_m(di, si))]),
            _row("NADF, |u_k| ≤ 1 (Fig. 34-35)", sat, paper["saturated"],
                 [fmt(path_deviation_m(sat, si))])]
    md = f"""{_setup_text(base)} The priority nearest-neighbour protocol (eq. 4, ε = 1 m,
L = 1) chooses each agent's neighbour afresh at every step, instead of the fixed graph.

{_outcomes(rows, ["largest path deviation from Fig. 31 (m)"])}

With the protocol the neighbour can switch, and then Uc turns abruptly; NADF answers a
switch with a force of about Kd·|Ẋ⊥|, which is where this run's largest effort comes
from (see Fig. 33's spikes), far above the initial |Uc|. Saturation clips those spikes.
"""
    return Section(md, (f1,))


def fig36_39(ctx: Context) -> Section:
    dt, paper = 0.01, ctx.paper
    ang = 2 * np.pi * np.arange(5) / 5
    X0 = np.column_stack([np.cos(ang), np.sin(ang)])
    wide = CarParams(max_steer_rad=math.radians(85.0))
    real = CarParams(max_steer_rad=math.radians(35.0))
    base = SimConfig(dynamics="car", graph="cycle", K1=paper["K1"], gain=1.0, dt_s=dt,
                     delta_m=0.05, hold_s=2.0, max_steps=round(ctx.settings.t_max_s / dt),
                     stall_window_s=20.0, record_every=5, heading_rad=0.0)
    cases = [(K2, name, car) for K2 in paper["K2"] for name, car in (("85°", wide),
                                                                      ("35°", real))]
    results = ctx.run_all([replace(base, K2=K2, car=car) for K2, _, car in cases], X0)
    runs = {(K2, name): r for (K2, name, _), r in zip(cases, results, strict=True)}
    r4, r10 = runs[(4.0, "85°")], runs[(10.0, "85°")]
    fig, axes = ctx.subplots(2, 3, (13, 8))
    plot_paths(axes[0, 0], r4, "Fig. 36: cars, K1 = 0.5, K2 = 4 (steering ±85°)")
    plot_paths(axes[0, 1], r10, "Fig. 39: K1 = 0.5, K2 = 10 (steering ±85°)")
    plot_paths(axes[0, 2], runs[(4.0, "35°")],
               "K2 = 4 with a ±35° steering stop (not in paper)")
    t = r4.trajectory_steps * dt
    th = r4.state_trajectory[:, 4, 2]
    uc = r4.guidance_trajectory[:, 4]
    axes[1, 0].plot(t, np.degrees(th), label="θ, agent 5")
    axes[1, 0].plot(t, np.degrees(np.arctan2(uc[:, 1], uc[:, 0])), "--", label="arg Uc")
    label_axes(axes[1, 0], "Fig. 37: orientation of agent 5 (deg), K2 = 4", x="t (s)",
               grid=True, legend=7)
    plot_controls(axes[1, 1], r4, 4, "Fig. 38: control signals of agent 5 (ω_h rad/s, φ rad)")
    plot_diameter(axes[1, 2], [(f"K2 = {k:g}, ±{n}", r) for (k, n), r in runs.items()],
                  "largest inter-agent distance")
    f1 = ctx.save(fig, "fig36_39_cars.png")

    def heading_err(r: SimResult) -> float:
        u = r.guidance_trajectory[:, 4]
        th = r.state_trajectory[:, 4, 2]
        e = np.angle(np.exp(1j * (np.arctan2(u[:, 1], u[:, 0]) - th)))
        n = e.size
        return float(np.degrees(np.abs(e[n // 10: n // 2]).mean()))

    rows = [_row(f"K2 = {K2:g}, steering ±{name}", r,
                 paper[f"K2 = {K2:g}"] if name == "85°" else "not in the paper",
                 [fmt(heading_err(r))]) for (K2, name), r in runs.items()]
    md = f"""Setup: five cars on the unit circle, all heading +x, the Fig. 19 graph, gain
a = 1, K1 = {paper["K1"]:g}, kinematic bicycle with r = 5 cm, Ln = 25 cm, dt = control period
= 10 ms, δ = 0.05 m held 2 s. The paper only bounds the steering by |φ| < π/2; runs
with ±85° stand for that, runs with a ±35° stop (typical for a real car) are added.

{_outcomes(rows, ["mean |arg Uc − θ|, agent 5, early (deg)"])}

* With nearly unlimited steering the cars converge, and K2 = 10 keeps the heading closer
  to arg Uc and converges sooner than K2 = 4, as the paper says.
* **With a realistic steering stop they do not rendezvous.** Speed is K1·|Uc|, which
  shrinks as the group closes, but the turning radius can never be below
  Ln / tan φ_max ({real.wheelbase_m / math.tan(real.max_steer_rad):.2f} m at 35°), so
  once the group is smaller than a few turning radii the cars circle around each other
  instead of closing. Prop. 7's argument assumes θ ≈ arg Uc is achievable (the turn rate
  K2·Δθ is always available); a bounded steering angle breaks that at low speed. A car
  law that reverses, manoeuvres and stops does gather with this stop (the sections
  beyond the paper, at the end).
* Eq. 48's printed ω = r·Ln·ω_h·tan φ is not used (units m·rad/s); ω = v·tan φ / Ln.
"""
    return Section(md, (f1,))


def fig40_43(ctx: Context) -> Section:
    dt = 0.02
    X0 = np.array([[0.0, 0.0, 100.0], [300.0, -400.0, 100.0]])
    lam0 = np.array([[20.0, 0.0, 0.0], [20.0, 0.0, math.pi / 2]])
    base = SimConfig(dynamics="pointmass_aircraft", eps_m=0.0, L=1, gain=1.0, dt_s=dt,
                     delta_m=1.0, max_steps=round(ctx.settings.t_max_s / dt),
                     stall_window_s=0.0, record_every=5, dxm_every_s=1.0)
    # With two agents the priority protocol (L = 1) always picks the other one, so the
    # mutual pairing is the graph ((1,), (0,)).
    mutual, follow = ctx.run_all([replace(base, graph=((1,), (0,))),
                                  replace(base, graph=((), (0,)))], X0, initial_state=lam0)

    fig, rows, headings = ctx.figure(13, 8), [], []
    for k, (title, name, r) in enumerate((
            ("both follow each other (L = 1)", "mutual (each follows the other)", mutual),
            ("jet 2 follows jet 1", "jet 2 follows jet 1", follow))):
        st, t, c = r.state_trajectory, r.trajectory_steps * dt, r.control_trajectory[:, 1]
        d = np.degrees(np.abs(np.angle(np.exp(1j * (st[:, 1, 5] - st[:, 0, 5])))))
        sep = np.linalg.norm(st[:, 1, :3] - st[:, 0, :3], axis=1)
        ax = fig.add_subplot(2, 3, 1 + 3 * k, projection="3d")
        for i in range(2):
            P = r.trajectory_m[:, i]
            ax.plot(P[:, 0], P[:, 1], P[:, 2], lw=0.8, label=f"jet {i + 1}")
        label_axes(ax, f"Fig. 40: {title}", legend=7)
        ax2 = fig.add_subplot(2, 3, 2 + 3 * k)
        ax2.plot(t, d, label="|ψ2 − ψ1| (deg)")
        ax2.plot(t, sep / 10, label="separation / 10 (m)")
        label_axes(ax2, x="t (s)", grid=True, legend=7)
        ax3 = fig.add_subplot(2, 3, 3 + 3 * k)
        ax3.plot(t, np.degrees(c[:, 2]), label="bank η (deg)")
        ax3.plot(t, c[:, 0], label="F_T (N)")
        ax3.plot(t, c[:, 1], label="F_N (N)")
        label_axes(ax3, "Figs. 41-43: jet 2 controls", x="t (s)", grid=True, legend=7)
        h = slice(d.size // 2, None)
        z = r.trajectory_m[:, :, 2]
        rows.append([
            name, f"{d[h].mean():.0f}° (range {d[h].min():.0f}-{d[h].max():.0f}°)",
            f"{sep[h].min():.0f}-{sep[h].max():.0f}", f"{np.degrees(np.abs(c[:, 2]).max()):.0f}°",
            f"{c[:, 0].min():.0f} … {c[:, 0].max():.0f}", f"{c[:, 1].max():.0f}",
            f"{z.min():.0f}-{z.max():.0f}"])
        headings.append((float(d[h].mean()), float(d[-1]), float(sep[-1])))
    f1 = ctx.save(fig, "fig40_43_aircraft.png")
    g, (hd_mutual, hd_follow) = base.aircraft_gains, headings
    md = f"""Setup: two point-mass aircraft (eq. 58, m = {base.aircraft.mass_kg:g} kg)
airborne at 100 m, 20 m/s, headings 0° and 90°, 500 m apart; guidance Uc = a(X_j − X_i),
a = 1 1/s, made feasible (speed {g.v_min_mps:g}-{g.v_max_mps:g} m/s, climb
±{math.degrees(g.climb_max_rad):.0f}°), then the gradient law of eqs. 61-64 with
J_u = ∂Q/∂U (erratum: the printed ∂F/∂U is identically zero), bank ±
{math.degrees(g.bank_max_rad):.0f}°, dt = 20 ms. (No runway model: the paper's "taking
off" is not reproduced; both start in the air.)

{table(["pairing", "heading difference, second half", "separation, second half (m)",
        "jet 2 max bank", "jet 2 F_T (N)", "jet 2 max F_N (N)", "altitude range (m)"], rows)}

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
    return Section(md, (f1,))


EXPERIMENTS = (
    Experiment("fig20_24", "Figs. 20-24: double integrators on the Fig. 19 graph", fig20_24,
               quick=Settings(t_max_s=150.0), full=Settings(t_max_s=300.0),
               paper={"single": "converges", "plain": "fails to converge",
                      "nadf": "converges; paths almost those of Fig. 20; convergence rate "
                              "unaffected",
                      "kd0": "converges with large transients",
                      "nadf_small_b": "Prop. 6: any b > 0, Kd > 0 converges"}),
    Experiment("fig25", "Fig. 25: actuator saturation", fig25,
               quick=Settings(t_max_s=150.0), full=Settings(t_max_s=300.0),
               paper={"unsaturated": "max fx = 15.5, fy = 12.5",
                      "saturated": "minimal effect on reaching a meeting point"}),
    Experiment("fig26_27", "Figs. 26-27: communication delay", fig26_27,
               quick=Settings(t_max_s=250.0), full=Settings(t_max_s=400.0),
               paper={"delays_s": (0.0, 0.5, 1.0, 2.0), "no delay": "converges",
                      "delayed": "reaches a meeting point; only convergence is slower"}),
    Experiment("fig28_29", "Figs. 28-29: external drift forces", fig28_29,
               quick=Settings(t_max_s=150.0), full=Settings(t_max_s=300.0),
               paper={"drift": DRIFT, "delay_s": 2.0, "drift only": "reaches consensus",
                      "drift and delay": "reaches a rendezvous location"}),
    Experiment("fig30", "Fig. 30: cooperative tracking of a driven agent", fig30,
               quick=Settings(t_max_s=60.0), full=Settings(t_max_s=200.0),
               paper={"tracking": "the other four closely track it"}),
    Experiment("fig31_35", "Figs. 31-35: the nearest-neighbour protocol", fig31_35,
               quick=Settings(t_max_s=150.0), full=Settings(t_max_s=300.0),
               paper={"single": "converges", "nadf": "paths almost identical to Fig. 31",
                      "saturated": "trajectories not significantly affected"}),
    Experiment("fig36_39", "Figs. 36-39: car-like UGVs", fig36_39,
               quick=Settings(t_max_s=60.0), full=Settings(t_max_s=120.0),
               paper={"K1": 0.5, "K2": (4.0, 10.0), "K2 = 4": "converge (Fig. 36)",
                      "K2 = 10": "better aligned, improved (Fig. 39)"}),
    Experiment("fig40_43", "Figs. 40-43: point-mass aircraft", fig40_43,
               quick=Settings(t_max_s=60.0), full=Settings(t_max_s=300.0)),
)
