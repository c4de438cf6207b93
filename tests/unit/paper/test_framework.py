"""The paper framework (rdv/paper/framework.py, registry.py, cli.py): one experiment type,
one context passed to every experiment, one report writer, no hidden state."""

from __future__ import annotations

import io
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from rdv.cli import main as rdv
from rdv.paper.framework import (
    Context,
    Experiment,
    Section,
    Settings,
    label_axes,
    registry,
    table,
    write_report,
)
from rdv.paper.registry import EXPERIMENTS
from rdv.sim.core import SimConfig

pytestmark = pytest.mark.unit

# Five single integrators in a 10 m box: a run takes milliseconds.
TINY = SimConfig(n_agents=5, box_m=10.0, eps_m=1.0, L=1, max_steps=2_000, record_every=10)


def _gather(ctx: Context) -> Section:
    """An experiment as a newcomer writes one: settings, seeds, runs, a figure, a table."""
    runs = ctx.run_all([replace(TINY, seed=s, n_agents=ctx.settings.n_agents)
                        for s in ctx.seeds])
    fig, ax = ctx.subplots(1, 1, (4, 3))
    for r in runs:
        ax.semilogy(r.time_s, r.diameter_m)
    label_axes(ax, "diameter", x="t (s)", y="m")
    rows = [[str(r.config.seed), str(len(r.final_m)), f"{r.Tc_time_s:.2f}", ctx.paper["claim"]]
            for r in runs]
    return Section(table(["seed", "N", "Tc (s)", "paper"], rows), (ctx.save(fig, "gather.png"),))


GATHER = Experiment("gather", "Gathering: five agents", _gather,
                    quick=Settings(n_agents=5), full=Settings(seeds=3, n_agents=6),
                    paper={"claim": "meets"})


def test_a_new_experiment_is_one_function_and_one_entry(tmp_path):
    for quick, n_seeds, n in ((True, 1, 5), (False, 3, 6)):
        out = tmp_path / ("quick" if quick else "full")
        path = write_report([GATHER], out, quick, preamble="**Choices:** none.",
                            progress=False)
        text = path.read_text()
        assert f"--out {out}{' --quick' if quick else ''}`" in text
        assert "**Choices:** none.\n\n## Gathering: five agents\n\n| seed | N |" in text
        assert text.count(f"| {n} | ") == text.count("| meets |") == n_seeds
        assert "![gather](gather.png)" in text
        assert (out / "gather.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 2 | 6 |" in (tmp_path / "full" / "report.md").read_text()   # seeds 0, 1, 2


def test_a_run_is_computed_once_per_report_and_progress_says_which(tmp_path):
    seen = []

    def first(ctx: Context) -> Section:
        a, b = ctx.run_all([TINY, TINY])
        seen.extend([a, b, len(ctx.cache)])
        return Section("first")

    def second(ctx: Context) -> Section:
        seen.extend([ctx.run(TINY), ctx.run(TINY, np.asarray(ctx.run(TINY).initial_m) + 1.0)])
        return Section("second")

    exps = [Experiment(n, n, f, Settings(), Settings()) for n, f in (("one", first),
                                                                  ("two", second))]
    stream = io.StringIO()
    write_report(exps, tmp_path, True, stream=stream)
    a, b, cached, shared, shifted = seen
    assert a is b and cached == 1            # the same config twice: one run
    assert shared is a                        # the next experiment reuses it
    assert shifted is not a and shifted.initial_m[0, 0] == a.initial_m[0, 0] + 1.0
    log = stream.getvalue()
    assert "one: run 1/2: single_integrator, N = 5" in log
    assert "one: run 2/2 (cached)" in log and "two: run 1/1 (cached)" in log
    # a second report starts from an empty cache: nothing is kept between reports
    seen.clear()
    write_report(exps[:1], tmp_path, True, progress=False)
    assert seen[2] == 1 and seen[0] is not a


def test_context_settings_seeds_and_rng_come_from_the_experiment(tmp_path):
    def make(exp, quick):
        return Context.make(exp, tmp_path, quick, {}, None, lambda msg: None)

    quick, full = make(GATHER, True), make(GATHER, False)
    assert quick.settings.n_agents == 5 and quick.seeds == (0,)
    assert full.settings.n_agents == 6 and full.seeds == (0, 1, 2)
    assert full.paper["claim"] == "meets"
    # the rng depends on the experiment's name only, not on what else runs
    assert make(GATHER, True).rng.random() == make(GATHER, False).rng.random()
    assert make(replace(GATHER, name="other"), True).rng.random() != make(GATHER, True).rng.random()
    with pytest.raises(TypeError):
        GATHER.paper["claim"] = "x"           # the paper's values are read-only
    with pytest.raises(AttributeError, match="immutable"):
        GATHER.full.seeds = 10
    with pytest.raises(ValueError, match="seeds"):
        Settings(seeds=0)


def test_the_registry_holds_every_experiment_once_in_report_order():
    assert list(EXPERIMENTS) == ["fig1", "table1", "table2", "fig12", "fig11", "fig20_24",
                                 "fig25", "fig26_27", "fig28_29", "fig30", "fig31_35",
                                 "fig36_39", "fig40_43", "cars5", "cars20", "point20"]
    for name, exp in EXPERIMENTS.items():
        assert exp.name == name and exp.title and callable(exp.run)
        assert isinstance(exp.quick, Settings) and isinstance(exp.full, Settings)
        assert exp.full.seeds >= exp.quick.seeds
    with pytest.raises(ValueError, match="two experiments are named 'gather'"):
        registry([GATHER], [GATHER])
    with pytest.raises(TypeError):
        EXPERIMENTS["gather"] = GATHER        # read-only


def test_list_and_bad_names(capsys):
    assert rdv(["paper", "--list"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(EXPERIMENTS)
    assert rdv(["paper", "fig99"]) == 2
    assert "unknown experiment(s) fig99" in capsys.readouterr().err
    assert rdv(["paper", "fig1", "--rrd", "x.txt"]) == 2


def test_importing_and_drawing_switch_no_global_backend(tmp_path):
    """No import-time matplotlib.use, no pyplot: a figure gets its own Agg canvas."""
    code = f"""
import sys, matplotlib
before = dict.__getitem__(matplotlib.rcParams, "backend")
import rdv.cli.paper
from rdv.paper.registry import EXPERIMENTS
from rdv.paper.framework import Context
ctx = Context.make(EXPERIMENTS["fig1"], {str(tmp_path)!r}, True, {{}}, None, print)
fig, ax = ctx.subplots(1, 2, (4, 2))
ax[0].plot([0, 1], [1, 0])
path = ctx.save(fig, "x.png")
assert type(fig.canvas).__name__ == "FigureCanvasAgg", type(fig.canvas)
assert "matplotlib.pyplot" not in sys.modules
assert dict.__getitem__(matplotlib.rcParams, "backend") == before, before
print(path.stat().st_size)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) > 1000
