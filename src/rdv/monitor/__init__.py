"""``rdv monitor``: a Zenoh observer of a running swarm that draws it in Rerun.

:mod:`rdv.monitor.node` is the process, :mod:`rdv.monitor.swarm_view` its pure state
(frames, trails, events) and :mod:`rdv.monitor.rerun_log` the one module that imports
Rerun (the monitor's frames, and whole-swarm runs of ``rdv sim`` / ``rdv paper``).
"""
