"""What every experiment of ``rdv paper`` shares: the :class:`Experiment` type, the
:class:`Context` it is given, the tables, plots and figure files, and the report writer.

No hidden state: :func:`write_report` makes one run cache (and, with ``--rrd``, one
:class:`RrdSink`) per report and hands them to every experiment in its
:class:`Context`; figures get their own Agg canvas (no pyplot, no global backend).
"""

from __future__ import annotations

import os
import platform
import sys
import time
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType, SimpleNamespace
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
from scipy.spatial import cKDTree

from rdv.comms.output import atomic_file, viewer_command, write_text_atomic
from rdv.sim.core import SimConfig, SimResult
from rdv.sim.core import run as sim_run

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "Context", "Experiment", "RrdSink", "Section", "Settings", "fmt", "label_axes", "mean_sd",
    "path_deviation_m", "plot_controls", "plot_diameter", "plot_paths", "registry", "table",
    "verdict", "write_report",
]

TITLE = "Nearest Neighbor-based Rendezvous for Sparsely Connected Mobile Agents"


class Settings(SimpleNamespace):
    """One mode's knobs of an experiment (its ``quick`` or its ``full`` settings), read as
    attributes (``ctx.settings.t_max_s``); ``seeds`` is how many seeds it runs. Immutable."""

    def __init__(self, seeds: int = 1, **values: Any) -> None:
        if not isinstance(seeds, int) or seeds < 1:
            raise ValueError(f"seeds must be an int ≥ 1, got {seeds!r}")
        super().__init__(seeds=seeds, **values)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Settings are immutable")


@dataclass(frozen=True)
class Section:
    """What an experiment returns: its markdown body and the figures it saved."""

    markdown: str
    figures: tuple[Path, ...] = ()


@dataclass(frozen=True)
class Experiment:
    """One experiment: ``name`` (``rdv paper NAME``, ``--rrd`` file names), ``title`` (its
    heading in the report), ``run(ctx) -> Section``, the :class:`Settings` of ``--quick``
    and of the full run, and the paper's values and claims it is compared with
    (``ctx.paper``, read-only; empty beyond the paper)."""

    name: str
    title: str
    run: Callable[[Context], Section]
    quick: Settings
    full: Settings
    paper: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "paper", MappingProxyType(dict(self.paper)))


def registry(*groups: Iterable[Experiment]) -> Mapping[str, Experiment]:
    """The experiments of ``groups``, in that order, by name (read-only); names are unique."""
    out: dict[str, Experiment] = {}
    for exp in (e for group in groups for e in group):
        if exp.name in out:
            raise ValueError(f"two experiments are named {exp.name!r}")
        out[exp.name] = exp
    return MappingProxyType(out)


@dataclass
class RrdSink:
    """Where ``--rrd`` recordings go: ``<base stem>.<experiment>-<k>.rrd`` beside ``base``."""

    base: Path
    counts: dict[str, int] = field(default_factory=dict)
    written: list[Path] = field(default_factory=list)

    def record(self, result: SimResult, label: str) -> Path | None:
        """Write a run that kept its trajectory as a Rerun recording; return its path."""
        if result.config.record_every <= 0 or result.trajectory_m.size == 0:
            return None
        from rdv.monitor.rerun_log import save_sim_rrd

        k = self.counts[label] = self.counts.get(label, -1) + 1
        path = self.base.with_name(f"{self.base.stem}.{label}-{k}.rrd")
        self.written.append(save_sim_rrd(result, path, name=f"rdv paper {label} #{k}"))
        return path


RunKey = tuple[Any, ...]


@dataclass(frozen=True)
class Context:
    """Everything an experiment may use, passed to it explicitly.

    experiment, out_dir, quick   what runs, where its figures go, which settings apply.
    seeds   the seeds to run, 0 … settings.seeds − 1.
    rng     default_rng seeded from the experiment's name, for anything random outside
            the simulator (whose starts come from each SimConfig's seed): the same stream
            whichever other experiments run.
    cache   the report's simulator runs, shared by every experiment: a run several
            figures need (Fig. 22's) is computed once.
    rrd     with ``--rrd``, where the runs that keep a trajectory are recorded.
    say     progress: one short line about what is running now.
    """

    experiment: Experiment
    out_dir: Path
    quick: bool
    seeds: tuple[int, ...]
    rng: np.random.Generator
    cache: dict[RunKey, SimResult]
    rrd: RrdSink | None
    say: Callable[[str], None]

    @classmethod
    def make(cls, experiment: Experiment, out_dir: Path, quick: bool,
             cache: dict[RunKey, SimResult], rrd: RrdSink | None,
             say: Callable[[str], None]) -> Context:
        settings = experiment.quick if quick else experiment.full
        return cls(experiment, Path(out_dir), quick, tuple(range(settings.seeds)),
                   np.random.default_rng(zlib.crc32(experiment.name.encode())), cache, rrd,
                   say)

    @property
    def settings(self) -> Settings:
        return self.experiment.quick if self.quick else self.experiment.full

    @property
    def paper(self) -> Mapping[str, Any]:
        return self.experiment.paper

    def run(self, config: SimConfig, start: np.ndarray | None = None, *,
            initial_state: np.ndarray | None = None) -> SimResult:
        """:func:`rdv.sim.core.run`, once per report for the same arguments."""
        return self.run_all([config], start, initial_state=initial_state)[0]

    def run_all(self, configs: Sequence[SimConfig], start: np.ndarray | None = None, *,
                initial_state: np.ndarray | None = None) -> list[SimResult]:
        """Run every config (from ``start`` (N, M) and ``initial_state`` when given),
        saying which run of how many is under way; cached runs are not run again."""
        out = []
        for k, cfg in enumerate(configs):
            key = (cfg, _array_key(start), _array_key(initial_state))
            n = len(start) if start is not None else (
                len(cfg.start) if cfg.start is not None else cfg.n_agents)
            self.say(f"run {k + 1}/{len(configs)}{' (cached)' if key in self.cache else ''}: "
                     f"{cfg.dynamics}, N = {n}, ε = {cfg.eps_m:g}, L = {cfg.L}, seed {cfg.seed}")
            if key not in self.cache:
                self.cache[key] = sim_run(cfg, start, initial_state=initial_state)
                if self.rrd is not None:
                    self.rrd.record(self.cache[key], self.experiment.name)
            out.append(self.cache[key])
        return out

    def figure(self, width_in: float, height_in: float) -> Figure:
        """A new figure on its own Agg canvas (no pyplot: nothing global changes)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(width_in, height_in))
        FigureCanvasAgg(fig)
        return fig

    def subplots(self, rows: int, cols: int, size_in: tuple[float, float],
                 **kw: Any) -> tuple[Figure, Any]:
        """:meth:`figure` with a rows × cols grid of axes (one Axes for 1 × 1)."""
        fig = self.figure(*size_in)
        return fig, fig.subplots(rows, cols, **kw)

    def save(self, fig: Figure, name: str) -> Path:
        """Lay out ``fig`` and write it as ``out_dir/name`` (PNG); return the path."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        with atomic_file(self.out_dir / name) as tmp:   # whole or not at all, no symlink
            fig.savefig(tmp, dpi=110, format="png")
        return self.out_dir / name


def _array_key(a: np.ndarray | None) -> tuple | None:
    return None if a is None else (np.shape(a), np.asarray(a).dtype.str,
                                   np.asarray(a).tobytes())


# --------------------------------------------------------------------------- tables


def fmt(x: float | bool | None, nd: int = 3) -> str:
    """A number to ``nd`` significant digits; None as —, a bool as yes / no."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.{nd}g}" if np.isfinite(x) else str(x)


def mean_sd(x: Sequence[float] | np.ndarray, nd: int = 3) -> str:
    """Mean ± sample s.d. of the finite values (one value alone; none as —)."""
    x = np.asarray(x, dtype=float)
    ok = x[np.isfinite(x)]
    if ok.size == 0:
        return "—"
    if ok.size == 1:
        return f"{ok[0]:.{nd}g}"
    return f"{ok.mean():.{nd}g} ± {ok.std(ddof=1):.{nd - 1 if nd > 1 else 1}g}"


def table(head: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def verdict(ok: bool) -> str:
    return "**agrees**" if ok else "**differs**"


# --------------------------------------------------------------------------- plots


def label_axes(ax: Axes, title: str | None = None, *, x: str | None = None,
               y: str | None = None, legend: int | None = None, grid: bool = False,
               **props: Any) -> None:
    """A 9 pt title, axis labels, a legend in ``legend`` pt, a light grid, and any other
    properties of ``ax.set`` (``yscale="log"``, ``aspect="equal"``)."""
    if title is not None:
        ax.set_title(title, fontsize=9)
    ax.set(**{k: v for k, v in (("xlabel", x), ("ylabel", y)) if v is not None}, **props)
    if grid:
        ax.grid(alpha=0.3)
    if legend is not None:
        ax.legend(fontsize=legend)


def plot_paths(ax: Axes, r: SimResult, title: str, ref: SimResult | None = None) -> None:
    """Each agent's x-y path (start o, end x), over ``ref``'s paths in grey."""
    P = r.trajectory_m
    for i in range(P.shape[1]):
        if ref is not None:
            ax.plot(ref.trajectory_m[:, i, 0], ref.trajectory_m[:, i, 1], color="0.75",
                    lw=2.5, zorder=1)
        line, = ax.plot(P[:, i, 0], P[:, i, 1], lw=1.0, zorder=2, label=f"agent {i + 1}")
        ax.plot(P[0, i, 0], P[0, i, 1], "o", color=line.get_color(), zorder=3)
        ax.plot(P[-1, i, 0], P[-1, i, 1], "x", color="k", zorder=3)
    label_axes(ax, title, x="x (m)", y="y (m)", grid=True, aspect="equal",
               adjustable="datalim")


def plot_diameter(ax: Axes, runs: list[tuple[str, SimResult]], title: str) -> None:
    """The swarm diameter of each labelled run against time (log scale), and δ."""
    for label, r in runs:
        ax.semilogy(r.time_s, np.maximum(r.diameter_m, 1e-6), label=label)
    ax.axhline(runs[0][1].config.delta_m, color="k", ls=":", lw=0.8)
    ax.grid(alpha=0.3, which="both")
    label_axes(ax, title, x="t (s)", y="largest inter-agent distance (m)", legend=7)


def plot_controls(ax: Axes, r: SimResult, agent: int, title: str) -> None:
    """The applied control components of one agent against time."""
    t = r.trajectory_steps * r.config.dt_s
    for c, name in enumerate(r.control_names):
        ax.plot(t, r.control_trajectory[:, agent, c], lw=0.8, label=name)
    label_axes(ax, title, x="t (s)", grid=True, legend=7)


def path_deviation_m(r: SimResult, ref: SimResult, step_m: float = 0.01) -> float:
    """Largest distance of any point of r's paths from the same agent's path in ref, m
    (ref's path resampled every ``step_m``)."""
    worst = 0.0
    for i in range(r.trajectory_m.shape[1]):
        path = ref.trajectory_m[:, i]
        seg = np.diff(path, axis=0)
        n = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / step_m).astype(int))
        dense = np.concatenate([path[:1]] + [
            path[k] + (np.arange(1, n[k] + 1) / n[k])[:, None] * seg[k]
            for k in range(seg.shape[0])])
        d, _ = cKDTree(dense).query(r.trajectory_m[:, i])
        worst = max(worst, float(d.max()))
    return worst


# --------------------------------------------------------------------------- report


def write_report(experiments: Sequence[Experiment], out_dir: Path, quick: bool, *,
                 preamble: str = "", progress: bool = True, rrd: Path | None = None,
                 stream: TextIO = sys.stderr) -> Path:
    """Run ``experiments`` in order and write ``out_dir/report.md``; return its path.

    ``preamble``: markdown for the header (the choices the paper leaves open). Progress
    (which experiment, which run of how many) goes to ``stream``. With ``rrd``, each run
    that keeps its trajectory is also written as ``<rrd stem>.<experiment>-<k>.rrd``
    beside ``rrd``, and the paths are listed on ``stream`` at the end.
    """
    from tqdm import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache: dict[RunKey, SimResult] = {}
    sink = RrdSink(rrd) if rrd is not None else None
    bar = tqdm(total=len(experiments), desc="rdv paper", unit="exp", file=stream,
               disable=not progress, leave=False)
    parts, timings = [], []
    t_all = time.perf_counter()
    try:
        for exp in experiments:
            say = _progress(bar, exp.name)
            say(exp.title)
            t0 = time.perf_counter()
            section = exp.run(Context.make(exp, out_dir, quick, cache, sink, say))
            timings.append((exp.name, time.perf_counter() - t0))
            parts.append(f"## {exp.title}\n\n{section.markdown.strip()}\n")
            parts += [f"![{p.stem}]({_relative(p, out_dir)})\n" for p in section.figures]
            bar.update(1)
    finally:
        bar.close()
        for p in sink.written if sink is not None else ():
            print(f"recording: {p}  (open it with: {viewer_command(p)})", file=stream)
    header = f"""# Reproducing "{TITLE}"

Generated by `rdv paper {" ".join(e.name for e in experiments)} --out {out_dir}\
{" --quick" if quick else ""}`
{"(**quick mode**: fewer seeds and parameter values, smaller swarms; run without --quick "
 "for the full version)" if quick else "(full run)"}.

Every number here was measured by this software in this run; the paper's values sit
beside them. Where they disagree the text says so.

**Machine:** {platform.platform()}, {os.cpu_count()} logical CPUs, Python
{platform.python_version()}, numpy {np.__version__}. Wall time: {time.perf_counter() - t_all:.0f} s
({", ".join(f"{n} {t:.0f} s" for n, t in timings)}).
"""
    path = out_dir / "report.md"
    write_text_atomic(path, header + (f"\n{preamble.strip()}\n" if preamble else "")
                      + "\n" + "\n".join(parts))
    return path


def _progress(bar: Any, name: str) -> Callable[[str], None]:
    """``say(msg)`` for one experiment: its name and ``msg`` beside the progress bar."""
    return lambda msg: bar.set_postfix_str(f"{name}: {msg}"[:90], refresh=True)


def _relative(path: Path, base: Path) -> Path:
    return path.relative_to(base) if path.is_relative_to(base) else path
