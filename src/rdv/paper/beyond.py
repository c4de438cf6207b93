"""Beyond the paper: ground robots that meet as real ones can. Bodies with a size, a
separation the agents keep without a planner (:mod:`rdv.math.separation`), and cars with
a real ±35° steering stop that gather (:func:`rdv.math.control.car_gather_command`),
judged "gathered" (:func:`rdv.math.metrics.gathered`): every body within a gathering
radius R_g of one common centre, with no contact.

Three experiments, after Figs. 36-39:

* ``cars5``: the five cars of Figs. 36-39 (the Fig. 19 graph, the paper's start on the
  unit circle, all heading +x), with the ±35° stop: section IV's law as printed against
  the gathering law, as points and as bodies;
* ``cars20``: twenty cars on the priority nearest-neighbour protocol from a random start
  (the shipped scenario ``cars``), both laws, and the gathering law over ε;
* ``point20``: twenty single integrators from the same starts: the paper's point model
  (unchanged), bodies with no separation (what contact looks like), and bodies that keep
  one, over ε.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import numpy as np

from rdv.kinds import KINDS
from rdv.math.dynamics import CarParams
from rdv.math.metrics import enclosing_radius_m, gathering_radius_m
from rdv.paper.framework import (
    Context,
    Experiment,
    Section,
    Settings,
    fmt,
    label_axes,
    mean_sd,
    table,
)
from rdv.scenario import SCENARIO_DIR, Scenario, parse_scenario
from rdv.sim.core import SimConfig, SimResult
from rdv.sim.scenario import config_from_scenario

__all__ = ["EXPERIMENTS"]

REAL = CarParams(max_steer_rad=math.radians(35.0))      # r = 5 cm, Ln = 25 cm, ±35°
R_MIN_M = REAL.wheelbase_m / math.tan(REAL.max_steer_rad)
DT_S = 0.01
SETTLE_S = 10.0                # after gathering, each run goes on this long: what then?
CARS = SCENARIO_DIR / "cars.toml"


def _law(law: str, **kw: float) -> object:
    """The car's control parameters for ``law`` ("paper" or "gather"), ±35°."""
    table_ = {"law": law, "K1": 0.5, "K2": 4.0, "max_steer_rad": REAL.max_steer_rad, **kw}
    return KINDS["car"].control_params(table_)


def _radius_series(r: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """(t (T,), the smallest enclosing circle's radius (T,) m) at the recorded steps."""
    return (r.trajectory_steps * r.config.dt_s,
            np.array([enclosing_radius_m(P)[1] for P in r.trajectory_m]))


def _speed(r: SimResult) -> np.ndarray:
    """Each recorded step's largest speed over the agents (T,), m/s."""
    s, m = r.state_trajectory, r.trajectory_m.shape[2]
    if r.config.dynamics == "car":
        return np.abs(s[:, :, 3]).max(axis=1)
    return np.sqrt((s[:, :, m:2 * m] ** 2).sum(axis=2)).max(axis=1)


def _at_rest(r: SimResult, tol_mps: float = 1e-3) -> bool:
    return bool(_speed(r)[-1] <= tol_mps)


def _gap(r: SimResult) -> float | None:
    return None if r.min_gap_m is None else float(r.min_gap_m.min())


def _met(r: SimResult) -> str:
    if r.converged:
        return "gathered" if r.config.sized else "met (δ)"
    if r.config.sized and r.contact_events:
        return "no (in contact)"
    if _at_rest(r):
        return "no (at rest)"
    return "no (stalled)" if r.stalled else f"no (within {r.steps * r.config.dt_s:.0f} s)"


def _discs(ax: object, r: SimResult, radii: np.ndarray) -> None:
    from matplotlib.patches import Circle

    for p, rad in zip(r.final_m, radii, strict=True):
        ax.add_patch(Circle((p[0], p[1]), rad, fill=False, lw=0.8, color="k"))


def _paths(ax: object, r: SimResult, title: str, radii: np.ndarray | None = None) -> None:
    P = r.trajectory_m
    for i in range(P.shape[1]):
        line, = ax.plot(P[:, i, 0], P[:, i, 1], lw=0.8)
        ax.plot(P[0, i, 0], P[0, i, 1], "o", ms=3, color=line.get_color())
    if radii is not None and radii.max() > 0.0:
        _discs(ax, r, radii)
    label_axes(ax, title, x="x (m)", y="y (m)", grid=True, aspect="equal",
               adjustable="datalim")


# --------------------------------------------------------------------------- five cars


def cars5(ctx: Context) -> Section:
    s = ctx.settings
    ang = 2 * np.pi * np.arange(5) / 5
    X0 = np.column_stack([np.cos(ang), np.sin(ang)])
    # The ±35° run of Figs. 36-39 as it is there (the report computes it once).
    base = SimConfig(dynamics="car", graph="cycle", K1=0.5, K2=4.0, gain=1.0, dt_s=DT_S,
                     delta_m=0.05, hold_s=2.0, max_steps=round(s.t_max_s / DT_S),
                     stall_window_s=20.0, record_every=5, heading_rad=0.0, car=REAL)
    sized = dict(radius_m=s.radius_m, gap_m=s.gap_m, settle_s=SETTLE_S)
    cases = [("printed (eqs. 49-50)", "points", base),
             ("gathering", "points", replace(base, control=_law("gather"))),
             ("printed (eqs. 49-50)", "bodies", replace(base, **sized)),
             ("gathering", "bodies", replace(base, control=_law("gather"), **sized))]
    runs = ctx.run_all([c for _, _, c in cases], X0)
    keep = 2 * s.radius_m + s.gap_m
    r_g = gathering_radius_m(5, keep)

    fig, axes = ctx.subplots(2, 3, (13, 8))
    radii = np.full(5, s.radius_m)
    for ax, k, title in ((axes[0, 0], 0, "printed law, points: they circle"),
                         (axes[0, 1], 1, "gathering law, points"),
                         (axes[0, 2], 3, f"gathering law, bodies r = {s.radius_m:g} m")):
        _paths(ax, runs[k], title, radii if cases[k][1] == "bodies" else None)
    for (law, model, _), r in zip(cases, runs, strict=True):
        t, rad = _radius_series(r)
        axes[1, 0].plot(t, rad, label=f"{law}, {model}")
        axes[1, 1].semilogy(t, np.maximum(_speed(r), 1e-4), label=f"{law}, {model}")
    axes[1, 0].axhline(r_g, color="k", ls=":", lw=0.8, label="R_g (bodies)")
    axes[1, 0].axhline(R_MIN_M, color="0.5", ls="--", lw=0.8, label="R_min")
    label_axes(axes[1, 0], "smallest enclosing circle", x="t (s)", y="radius (m)",
               grid=True, legend=7)
    label_axes(axes[1, 1], "fastest car", x="t (s)", y="speed (m/s)", grid=True, legend=7)
    for (law, model, _), r in zip(cases, runs, strict=True):
        if r.min_gap_m is not None:
            axes[1, 2].plot(r.time_s, r.min_gap_m, label=f"{law}, {model}")
    axes[1, 2].axhline(s.gap_m, color="k", ls=":", lw=0.8, label="gap kept, s")
    label_axes(axes[1, 2], "smallest gap between bodies", x="t (s)", y="m", grid=True,
               legend=7)
    fig_path = ctx.save(fig, "beyond_cars5.png")

    rows = []
    for (law, model, _), r in zip(cases, runs, strict=True):
        _, rad = _radius_series(r)
        rows.append([law, model, _met(r), fmt(r.Tc_time_s), fmt(float(rad[-1])),
                     fmt(float(_speed(r)[-1])), fmt(_at_rest(r)),
                     fmt(_gap(r)), str(len(r.contact_events)) if r.config.sized else "—"])
    printed, gather, printed_b, gather_b = runs
    pr_rad, ga_rad = _radius_series(printed)[1][-1], _radius_series(gather)[1][-1]
    md = f"""Setup: the five cars of Figs. 36-39 (the Fig. 19 cycle, the unit circle, all
heading +x, K1 = 0.5, K2 = 4, r = 5 cm, Ln = 25 cm) with a ±35° steering stop, so the
tightest turn is R_min = Ln / tan 35° = {R_MIN_M:.3f} m; dt = control period = {DT_S:g} s,
{s.t_max_s:g} s at most, stopped when the swarm has not shrunk for 20 s. As **points**
they are judged as in the paper (diameter ≤ δ = 0.05 m held 2 s); as **bodies** each is
a disc of r = {s.radius_m:g} m about its rear axle that keeps a gap s = {s.gap_m:g} m
(D = {keep:g} m) to every car, judged gathered with R_g(5, D) = {r_g:.3f} m, and runs on
for {SETTLE_S:g} s after it has gathered. (A disc that covers this car about its rear
axle, 0.3 m, would already be "gathered" at the paper's start, whose neighbours are
1.18 m apart: the start is small for the car. The twenty-car experiment uses 0.3 m.)
The gathering law: stop_m = 0.1 m, lookahead τ = 1 s. "Final" is the run's last step.

{table(["law", "model", "outcome", "Tc (s)", "final enclosing radius (m)",
        "final top speed (m/s)", "at rest", "smallest gap (m)", "contacts"], rows)}

* **As printed the cars never meet**: they settle into a ring of radius
  {pr_rad:.2f} m (R_min = {R_MIN_M:.2f} m) and chase each other round it at full lock
  (top speed {_speed(printed)[-1]:.2f} m/s at the end).
* **The gathering law {"brings them to rest" if _at_rest(gather) else "keeps moving"}**
  within {ga_rad:.2f} m of one centre ({ga_rad / R_MIN_M:.2f}·R_min), turning round
  targets inside their turning circles and reversing to targets behind. It cannot bring
  them to one point (a car cannot stop at a point with a chosen heading, and the law
  stops short), so the paper's δ criterion is not met.
* **As bodies**, {"both laws gather" if printed_b.converged and gather_b.converged else
  "the printed law " + ("gathers" if printed_b.converged else "does not gather") +
  " and the gathering law " + ("gathers" if gather_b.converged else "does not gather")},
  with {len(printed_b.contact_events) + len(gather_b.contact_events)} contacts: the
  barrier of rdv.math.separation limits every car's speed along its heading, so the
  printed law's ring cannot close below D. At the end the printed law's cars are
  {"at rest" if _at_rest(printed_b) else f"still moving ({_speed(printed_b)[-1]:.3f} m/s)"},
  the gathering law's {"at rest" if _at_rest(gather_b) else
  f"still moving ({_speed(gather_b)[-1]:.3f} m/s)"}.
"""
    return Section(md, (fig_path,))


# --------------------------------------------------------------------------- twenty cars


def _cars_scenario(seed: int, eps_m: float, law: str) -> Scenario:
    """The shipped scenario ``cars`` with another start seed, ε and car law."""
    data = tomllib.loads(CARS.read_text())
    data["random_agents"]["seed"] = seed
    data["agent_defaults"]["eps"] = eps_m
    control = data["agent_defaults"]["control"]
    if law == "paper":
        control.pop("stop_m", None)
    control["law"] = law
    return parse_scenario(data, str(CARS), "cars")


def _scenario_run(scn: Scenario, t_max_s: float) -> SimConfig:
    config, _ = config_from_scenario(scn, max_steps=round(t_max_s / scn.world.dt_s),
                                     stall_window_s=20.0, record_every=10,
                                     settle_s=SETTLE_S)
    return config


def cars20(ctx: Context) -> Section:
    s = ctx.settings
    cases = [("gathering", eps) for eps in s.eps_m] + [("printed (eqs. 49-50)", s.eps_m[-1])]
    configs = {(law, eps, seed): _scenario_run(_cars_scenario(
        1 + seed, eps, "paper" if law.startswith("printed") else "gather"), s.t_max_s)
        for law, eps in cases for seed in ctx.seeds}
    results = dict(zip(configs, ctx.run_all(list(configs.values())), strict=True))
    scn = _cars_scenario(1, s.eps_m[-1], "gather")
    r_g, keep = scn.gather_radius_m, scn.keep_m
    radii = np.array([a.radius_m for a in scn.agents])

    fig, axes = ctx.subplots(2, 2, (11, 9))
    first = results[("gathering", s.eps_m[-1], ctx.seeds[0])]
    _paths(axes[0, 0], first, f"gathering law, ε = {s.eps_m[-1]:g} m (discs at the end)",
           radii)
    _paths(axes[0, 1], results[("printed (eqs. 49-50)", s.eps_m[-1], ctx.seeds[0])],
           f"printed law, ε = {s.eps_m[-1]:g} m", radii)
    for (law, eps, seed), r in results.items():
        if seed != ctx.seeds[0]:
            continue
        label = f"{law}, ε = {eps:g}"
        axes[1, 0].plot(r.time_s, r.enclosing_m, label=label)
        axes[1, 1].plot(r.time_s, r.min_gap_m, label=label)
    axes[1, 0].axhline(r_g, color="k", ls=":", lw=0.8, label="R_g")
    label_axes(axes[1, 0], "smallest enclosing circle (first seed)", x="t (s)",
               y="radius (m)", grid=True, legend=7)
    axes[1, 1].axhline(scn.separation.gap_m, color="k", ls=":", lw=0.8, label="gap kept, s")
    label_axes(axes[1, 1], "smallest gap between cars (first seed)", x="t (s)", y="m",
               grid=True, legend=7)
    fig_path = ctx.save(fig, "beyond_cars20.png")

    rows, tally = [], {}
    for law, eps in cases:
        rs = [results[(law, eps, seed)] for seed in ctx.seeds]
        tally[(law, eps)] = (sum(r.converged for r in rs), sum(_at_rest(r) for r in rs),
                             sum(len(r.contact_events) for r in rs), len(rs))
        rows.append([law, fmt(eps), f"{tally[(law, eps)][0]} of {len(rs)}",
                     mean_sd([r.Tc_time_s if r.Tc_time_s is not None else np.nan
                              for r in rs]),
                     mean_sd([float(r.enclosing_m[-1]) for r in rs]),
                     fmt(min(_gap(r) for r in rs)), str(tally[(law, eps)][2]),
                     f"{tally[(law, eps)][1]} of {len(rs)}"])
    gather_rows = [(eps, tally[("gathering", eps)]) for eps in s.eps_m]
    small = [(eps, t) for eps, t in gather_rows if eps < 2 * r_g]
    big = [(eps, t) for eps, t in gather_rows if eps >= 2 * r_g] or gather_rows[-1:]
    printed = tally[("printed (eqs. 49-50)", s.eps_m[-1])]
    contacts = sum(t[2] for t in tally.values())
    md = f"""Setup: the shipped scenario `cars` (twenty cars, kinematic bicycle r = 5 cm,
Ln = 25 cm, ±35° stop; bodies of 0.3 m about the rear axle keeping a gap of
{scn.separation.gap_m:g} m, D = {keep:g} m; the priority protocol with L = 1, a = 1; random
start in a 20 m square, every car heading +x), in the whole-swarm simulator with
dt = control period = {DT_S:g} s (the scenario's agents act at 20 Hz), starts from the
scenario's generator with seeds {", ".join(str(1 + k) for k in ctx.seeds)}; gathered
when every car is within R_g(20, D) = {r_g:.2f} m of one centre with no contact, held
2 s; {s.t_max_s:g} s at most, stopped when the swarm has not shrunk for 20 s, and run on
for {SETTLE_S:g} s once gathered ("at rest" is then the last step's top speed ≤ 1 mm/s).

{table(["law", "ε (m)", "gathered", "Tc (s)", "final enclosing radius (m)",
        "smallest gap (m)", "contacts", "at rest at the end"], rows)}

* **The gathering law gathers twenty cars with the ±35° stop**, with no contact:
  {"; ".join(f"{t[0]} of {t[3]} runs at ε = {e:g} m" for e, t in gather_rows)}.
  A priority zone that can hold the gathered swarm, ε ≥ 2·R_g = {2 * r_g:.1f} m,
  {"gathers every run" if all(t[0] == t[3] for _, t in big) else "does not always gather"}
  here{"; smaller ones " + ("gather too, " if all(t[0] == t[3] for _, t in small) else
  "gather less often, ") + "more slowly" if small else ""}. The runs that do not gather
  jam: clumps of three to five form whose members are held D apart while each follows a
  member of its own clump just outside its ε (eq. 3 ranks it first), across the clump,
  blocked by the members between. Single integrators jam the same way (next
  experiment): it is the priority rule meeting the barrier, not the steering. With
  ε ≥ 2·R_g every clump that can form lies inside each member's β_i, so its members
  follow the nearest agent outside it; once the swarm is gathered each agent follows the
  farthest inside β_i, which only packs it tighter.
* **The printed law** (which never reverses) gathers in {printed[0]} of {printed[3]}
  runs and ends at rest in {printed[1]}: a car that points at a neighbour is held by the
  barrier at speed 0 and, unable to back off, stays there.
* {contacts} contacts in all these runs: the smallest gap stays at the kept gap s (the
  barrier holds it to within a few mm). The world process counts contacts the same
  way (`rdv up cars`).
"""
    return Section(md, (fig_path,))


# --------------------------------------------------------------------------- single integrators


def point20(ctx: Context) -> Section:
    s = ctx.settings
    scn = _cars_scenario(1, s.eps_m[-1], "gather")
    X0 = np.array([a.pose.position for a in scn.agents])
    radius, gap = 0.3, scn.separation.gap_m
    base = SimConfig(dynamics="single_integrator", gain=1.0, dt_s=DT_S, L=1, delta_m=0.1,
                     hold_s=2.0, max_steps=round(s.t_max_s / DT_S), stall_window_s=20.0,
                     record_every=10)
    cases = [("points (the paper)", eps, replace(base, eps_m=eps)) for eps in s.eps_m]
    cases += [("bodies, no gap kept", s.eps_m[0], replace(base, eps_m=s.eps_m[0],
                                                         radius_m=radius))]
    cases += [("bodies keeping the gap", eps, replace(base, eps_m=eps, radius_m=radius,
                                                      gap_m=gap, settle_s=SETTLE_S))
              for eps in s.eps_m]
    runs = ctx.run_all([c for _, _, c in cases], X0)

    fig, axes = ctx.subplots(1, 2, (11, 4.5))
    for (model, eps, _), r in zip(cases, runs, strict=True):
        t, rad = _radius_series(r)
        axes[0].semilogy(t, np.maximum(rad, 1e-3), label=f"{model}, ε = {eps:g}")
        if r.min_gap_m is not None:
            axes[1].plot(r.time_s, r.min_gap_m, label=f"{model}, ε = {eps:g}")
    axes[0].axhline(runs[-1].gather_limit_m, color="k", ls=":", lw=0.8, label="R_g")
    label_axes(axes[0], "smallest enclosing circle", x="t (s)", y="radius (m)", grid=True,
               legend=6)
    axes[1].axhline(0.0, color="r", lw=0.8)
    label_axes(axes[1], "smallest gap (bodies)", x="t (s)", y="m", grid=True, legend=6)
    fig_path = ctx.save(fig, "beyond_point20.png")

    rows = []
    for (model, eps, _), r in zip(cases, runs, strict=True):
        _, rad = _radius_series(r)
        rows.append([model, fmt(eps), _met(r), fmt(r.Tc_time_s), fmt(float(rad[-1])),
                     fmt(_gap(r)), str(len(r.contact_events)) if r.config.sized else "—"])
    md = f"""Setup: twenty single integrators (eq. 4, L = 1, a = 1, Euler, dt = {DT_S:g} s)
from the first start of the twenty-car experiment. **Points**: the paper's model, met
when the diameter is ≤ δ = 0.1 m held 2 s. **Bodies**: discs of 0.3 m; "no gap kept" is
the paper's protocol with sizes, "keeping the gap" adds the barrier with
s = {gap:g} m (D = {2 * radius + gap:g} m), gathered within R_g = {runs[-1].gather_limit_m:.2f} m.

{table(["model", "ε (m)", "outcome", "Tc (s)", "final enclosing radius (m)",
        "smallest gap (m)", "contacts"], rows)}

* **The point model is unaffected**: with no size and no gap the simulator runs the
  paper's protocol as before (the barrier is not evaluated; a unit test checks the
  paths bit for bit against eq. 4 stepped by hand), and it meets at a point.
* **Bodies that keep no gap collide**: the protocol drives them to one point, so every
  pair ends in contact (the contact episodes counted, once per pair).
* **Bodies that keep the gap** never touch, and gather once ε ≥ 2·R_g; at ε = 1 m they
  jam in clumps (the twenty-car experiment explains why).
"""
    return Section(md, (fig_path,))


EXPERIMENTS = (
    Experiment("cars5", "Beyond the paper: five cars with a ±35° steering stop gather",
               cars5, quick=Settings(t_max_s=60.0, radius_m=0.15, gap_m=0.05),
               full=Settings(t_max_s=120.0, radius_m=0.15, gap_m=0.05)),
    Experiment("cars20", "Beyond the paper: twenty cars with a ±35° stop gather on the "
               "nearest-neighbour protocol", cars20,
               quick=Settings(t_max_s=60.0, eps_m=(4.5,)),
               full=Settings(seeds=3, t_max_s=150.0, eps_m=(1.0, 2.0, 3.0, 4.5))),
    Experiment("point20", "Beyond the paper: twenty single integrators as points and as "
               "bodies", point20, quick=Settings(t_max_s=60.0, eps_m=(1.0, 4.5)),
               full=Settings(t_max_s=120.0, eps_m=(1.0, 4.5))),
)
