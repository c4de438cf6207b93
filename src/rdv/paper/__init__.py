"""``rdv paper``: the paper's figures and tables, re-run with the whole-swarm simulator.

Each experiment re-runs :func:`rdv.sim.core.run` (the same guidance, control and body
functions as the agent processes), draws its figures and puts every measured value
beside the paper's in ``report.md``. Where they disagree the report says so; nothing is
tuned toward the paper's numbers.

Modules:

* :mod:`rdv.paper.framework` — the :class:`~rdv.paper.framework.Experiment` type, the
  :class:`~rdv.paper.framework.Context` every experiment is given, tables, plots, figure
  files and the report writer;
* :mod:`rdv.paper.sec2_3` — sections II-III, single integrators (figs. 1, 11-15, tables
  1-2);
* :mod:`rdv.paper.sec5` — section V, dynamical agents (figs. 20-43);
* :mod:`rdv.paper.registry` — every experiment, in report order;
* :mod:`rdv.paper.cli` — ``rdv paper [NAME ...] [--quick] [--out DIR] [--rrd FILE]
  [--list]``.

Adding an experiment is one function and one registry entry:

1. Write ``def my_experiment(ctx: Context) -> Section`` in the module of its section
   (or a new module, e.g. one for experiments beyond the paper). Read its knobs from
   ``ctx.settings`` (the quick or the full ones) and the paper's values from
   ``ctx.paper``; run the simulator with ``ctx.run(config, start)`` or
   ``ctx.run_all(configs, start)`` (cached for the whole report, shown as progress,
   recorded with ``--rrd``), loop over ``ctx.seeds``, use ``ctx.rng`` for anything
   random; draw with ``fig = ctx.figure(w, h)`` and ``ctx.save(fig, "name.png")``
   (the helpers ``plot_paths``, ``plot_diameter``, ``plot_controls``, ``table``,
   ``fmt``, ``mean_sd`` and ``verdict`` are in the framework); return
   ``Section(markdown, (figure_path, ...))``. No globals, no pyplot.
2. Add ``Experiment("my_name", "Heading of its section", my_experiment,
   quick=Settings(...), full=Settings(seeds=5, ...), paper={...})`` to that module's
   ``EXPERIMENTS`` tuple. (A new module's tuple goes once into
   :data:`rdv.paper.registry.EXPERIMENTS`.) ``rdv paper my_name`` then runs it, and
   ``rdv paper`` runs it in its place in the report.
"""
