"""``rdv paper``: the paper's figures and tables, re-run with the whole-swarm simulator.

Every experiment re-runs :func:`rdv.sim.core.run` (the guidance, control and body
functions of the agent processes), draws its figures and sets each measured value beside
the paper's in ``report.md``; where they disagree the report says so. Nothing is tuned
toward the paper's numbers.

:mod:`~rdv.paper.framework` holds what experiments share (:class:`Experiment`, the
:class:`Context` each is given, tables, plots, the report writer); :mod:`~rdv.paper.sec2_3`
and :mod:`~rdv.paper.sec5` the experiments of sections II-III and V;
:mod:`~rdv.paper.registry` all of them in report order. The command, ``rdv paper``, is a
shell (:mod:`rdv.cli.paper`) over :func:`rdv.api.reproduce_paper`.

**Adding an experiment** is one function and one registry entry:

1. ``def my_experiment(ctx: Context) -> Section`` in its section's module, or in a new
   one (e.g. for experiments beyond the paper). It reads its knobs from ``ctx.settings``
   and the paper's values from ``ctx.paper``; runs the simulator with
   ``ctx.run_all(configs, start)`` (cached for the whole report, shown as progress,
   recorded with ``--rrd``), over ``ctx.seeds``, with ``ctx.rng`` for anything else
   random; draws with ``fig, axes = ctx.subplots(rows, cols, (w, h))``, the framework's
   ``plot_*`` and ``label_axes``, and ``ctx.save(fig, "name.png")``; and returns
   ``Section(markdown, (figure, ...))`` (``table``, ``fmt``, ``mean_sd``, ``verdict``
   help). No globals, no pyplot.
2. ``Experiment("my_name", "Its heading", my_experiment, quick=Settings(...),
   full=Settings(seeds=5, ...), paper={...})`` in that module's ``EXPERIMENTS``; a new
   module's tuple goes once into :data:`rdv.paper.registry.EXPERIMENTS`. Then
   ``rdv paper my_name`` runs it, and ``rdv paper`` runs it in its place.
"""
