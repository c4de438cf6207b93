"""The whole-swarm simulator: every agent of a swarm in one process, for the paper's
experiments (``rdv sim``, ``rdv paper``). Pure: no middleware, no processes.

:mod:`rdv.sim.core` holds the run loop, its config and result; the agents' bodies and
controllers are the kinds' (:mod:`rdv.kinds`), the guidance is :mod:`rdv.math.guidance`:
the same functions the agent and world processes run. :mod:`rdv.sim.scenario` makes a
run's config from a scenario file.
"""

from rdv.sim.core import DYNAMICS, SimConfig, SimResult, StepInfo, initial_positions, run

__all__ = ["DYNAMICS", "SimConfig", "SimResult", "StepInfo", "initial_positions", "run"]
