"""What every experiment of ``rdv paper`` shares: the :class:`Experiment` type, the
:class:`Context` it is given, its :class:`Section` of the report, the tables, plots and
figure files, and the report writer :func:`write_report`.

Nothing here is hidden state: the report writer makes one run cache (and, with
``--rrd``, one :class:`RrdSink`) per report and hands them to each experiment inside its
:class:`Context`; figures are made on their own Agg canvas (no pyplot, no global
backend), so importing this module changes nothing.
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
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
from scipy.spatial import cKDTree

from rdv.sim.core import SimConfig, SimResult
from rdv.sim.core import run as sim_run

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "Context", "Experiment", "RrdSink", "Section", "Settings", "fmt", "mean_sd",
    "path_deviation_m", "plot_controls", "plot_diameter", "plot_paths", "registry", "table",
    "verdict", "write_report",
]

TITLE = "Nearest Neighbor-based Rendezvous for Sparsely Connected Mobile Agents"
DPI = 110


# --------------------------------------------------------------------------- types


class Settings:
    """One mode's knobs of an experiment (its ``quick`` or its ``full`` settings).

    ``seeds`` is how many seeds the experiment runs (0 … seeds−1, :attr:`Context.seeds`);
    every other keyword is a named value read as an attribute (``ctx.settings.t_max_s``).
    Immutable.
    """

    __slots__ = ("_values", "seeds")

    def __init__(self, seeds: int = 1, **values: Any) -> None:
        if not isinstance(seeds, int) or seeds < 1:
            raise ValueError(f"seeds must be an int ≥ 1, got {seeds!r}")
        object.__setattr__(self, "seeds", seeds)
        object.__setattr__(self, "_values", MappingProxyType(dict(values)))

    def __getattr__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(f"no setting {name!r} (have: seeds, "
                                 f"{', '.join(self._values) or 'nothing else'})") from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Settings are immutable")

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Settings) and self.seeds == other.seeds
                and dict(self._values) == dict(other._values))

    __hash__ = None  # type: ignore[assignment]  # values may be lists

    def __repr__(self) -> str:
        kw = "".join(f", {k}={v!r}" for k, v in self._values.items())
        return f"Settings(seeds={self.seeds}{kw})"


@dataclass(frozen=True)
class Section:
    """What an experiment returns: its markdown body and the figures it saved."""

    markdown: str
    figures: tuple[Path, ...] = ()


@dataclass(frozen=True)
class Experiment:
    """One experiment of the report.

    name     the key on the command line (``rdv paper NAME``) and in ``--rrd`` file names.
    title    the heading of its section in the report.
    run      ``run(ctx) -> Section``: runs the simulator through ``ctx``, saves its
             figures with ``ctx.save`` and returns its markdown.
    quick, full   the :class:`Settings` of ``--quick`` and of the full run.
    paper    the paper's values and claims the run compares against (read-only;
             ``ctx.paper``); empty for experiments beyond the paper.
    """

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


# --------------------------------------------------------------------------- context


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

        k = self.counts.get(label, 0)
        self.counts[label] = k + 1
        path = self.base.with_name(f"{self.base.stem}.{label}-{k}.rrd")
        save_sim_rrd(result, path, name=f"rdv paper {label} #{k}")
        self.written.append(path)
        return path


RunKey = tuple[Any, ...]


@dataclass(frozen=True)
class Context:
    """Everything an experiment may use, passed to it explicitly.

    experiment   the experiment being run (its name, settings and the paper's values).
    out_dir      where figures go (the report's directory).
    quick        ``--quick``: the experiment's ``quick`` settings apply, else ``full``.
    seeds        the seeds to run, 0 … settings.seeds − 1.
    rng          numpy's default_rng seeded from the experiment's name, for anything
                 random outside the simulator (whose starts come from each SimConfig's
                 seed): the same stream whichever other experiments run.
    cache        simulator runs of this report, shared by every experiment: a run
                 several figures need (Fig. 22's) is computed once.
    rrd          with ``--rrd``, where the runs that keep a trajectory are recorded.
    say          progress: one short line about what is running now.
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
    def make(cls, experiment: Experiment, out_dir: Path, quick: bool, *,
             cache: dict[RunKey, SimResult] | None = None, rrd: RrdSink | None = None,
             say: Callable[[str], None] | None = None) -> Context:
        settings = experiment.quick if quick else experiment.full
        return cls(experiment, Path(out_dir), quick, tuple(range(settings.seeds)),
                   np.random.default_rng(zlib.crc32(experiment.name.encode())),
                   {} if cache is None else cache, rrd, say or _quiet)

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
            n = cfg.n_agents if start is None else len(start)
            cached = key in self.cache
            self.say(f"run {k + 1}/{len(configs)}{' (cached)' if cached else ''}: "
                     f"{cfg.dynamics}, N = {n}, ε = {cfg.eps_m:g}, L = {cfg.L}, seed {cfg.seed}")
            if not cached:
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

    def save(self, fig: Figure, name: str) -> Path:
        """Lay out ``fig`` and write it as ``out_dir/name`` (PNG); return the path."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        path = self.out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=DPI)
        return path


def _quiet(msg: str) -> None:
    """Progress that goes nowhere."""


def _array_key(a: np.ndarray | None) -> tuple | None:
    if a is None:
        return None
    a = np.asarray(a)
    return a.shape, a.dtype.str, a.tobytes()


# --------------------------------------------------------------------------- tables


def fmt(x: float | bool | None, nd: int = 3) -> str:
    """A number to ``nd`` significant digits; None as —, a bool as yes / no."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if not np.isfinite(x):
        return str(x)
    return f"{x:.{nd}g}"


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
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def verdict(ok: bool) -> str:
    return "**agrees**" if ok else "**differs**"


# --------------------------------------------------------------------------- plots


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
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def plot_diameter(ax: Axes, runs: list[tuple[str, SimResult]], title: str) -> None:
    """The swarm diameter of each labelled run against time (log scale), and δ."""
    for label, r in runs:
        ax.semilogy(r.time_s, np.maximum(r.diameter_m, 1e-6), label=label)
    ax.axhline(runs[0][1].config.delta_m, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("largest inter-agent distance (m)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)


def plot_controls(ax: Axes, r: SimResult, agent: int, title: str) -> None:
    """The applied control components of one agent against time."""
    t = r.trajectory_steps * r.config.dt_s
    for c, name in enumerate(r.control_names):
        ax.plot(t, r.control_trajectory[:, agent, c], lw=0.8, label=name)
    ax.set_xlabel("t (s)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def path_deviation_m(r: SimResult, ref: SimResult) -> float:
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


# --------------------------------------------------------------------------- report


class Status:
    """Progress on a stream: one line rewritten in place on a terminal, else one line
    per message."""

    def __init__(self, enabled: bool, stream: TextIO = sys.stderr) -> None:
        self.enabled, self.stream = enabled, stream
        self.tty = enabled and stream.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if not self.enabled:
            return
        line = f"rdv paper {time.perf_counter() - self.t0:5.0f} s  {msg}"
        if self.tty:
            width = os.get_terminal_size(self.stream.fileno()).columns - 1
            self.stream.write("\r" + line[:width] + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def prefixed(self, where: str) -> Callable[[str], None]:
        """``say(msg)`` for one experiment: its messages, each after ``where``."""
        return lambda msg: self(f"{where}: {msg}")

    def close(self) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


def write_report(experiments: Sequence[Experiment], out_dir: Path, quick: bool, *,
                 preamble: str = "", progress: bool = True, rrd: Path | None = None,
                 stream: TextIO = sys.stderr) -> Path:
    """Run ``experiments`` in order and write ``out_dir/report.md``; return its path.

    ``preamble`` is markdown for the header (the choices the paper leaves open). With
    ``rrd``, every run that keeps its trajectory is also written as a Rerun recording
    ``<rrd stem>.<experiment>-<k>.rrd`` beside ``rrd``; the paths are listed on
    ``stream`` at the end, where the progress goes too.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache: dict[RunKey, SimResult] = {}
    sink = RrdSink(rrd) if rrd is not None else None
    status = Status(progress, stream)
    parts, timings = [], []
    t_all = time.perf_counter()
    try:
        for k, exp in enumerate(experiments):
            say = status.prefixed(f"[{k + 1}/{len(experiments)}] {exp.name}")
            say(exp.title)
            t0 = time.perf_counter()
            section = exp.run(Context.make(exp, out_dir, quick, cache=cache, rrd=sink,
                                           say=say))
            timings.append((exp.name, time.perf_counter() - t0))
            parts.append(f"## {exp.title}\n\n{section.markdown.strip()}\n")
            parts += [f"![{p.stem}]({_relative(p, out_dir)})\n" for p in section.figures]
    finally:
        status.close()
        for p in sink.written if sink is not None else ():
            print(f"recording: {p}  (open it with: rerun {p})", file=stream)
    names = " ".join(e.name for e in experiments)
    header = f"""# Reproducing "{TITLE}"

Generated by `rdv paper {names} --out {out_dir}{" --quick" if quick else ""}`
{"(**quick mode**: fewer seeds and parameter values, smaller swarms; run without --quick "
 "for the full version)" if quick else "(full run)"}.

Every number here was measured by this software in this run; the paper's values sit
beside them. Where they disagree the text says so.

**Machine:** {platform.platform()}, {os.cpu_count()} logical CPUs, Python
{platform.python_version()}, numpy {np.__version__}. Wall time: {time.perf_counter() - t_all:.0f} s
({", ".join(f"{n} {t:.0f} s" for n, t in timings)}).
"""
    path = out_dir / "report.md"
    path.write_text(header + (f"\n{preamble.strip()}\n" if preamble else "")
                    + "\n" + "\n".join(parts))
    return path


def _relative(path: Path, base: Path) -> Path:
    return path.relative_to(base) if path.is_relative_to(base) else path
