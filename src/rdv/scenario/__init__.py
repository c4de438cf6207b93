"""Scenarios: what a swarm is (its agents, their kinds and parameters, start poses), the
world's rules, the impairment and when it has converged, loaded from TOML.

:mod:`rdv.scenario.loader` reads and validates the files (its docstring gives the format);
the shipped ones are in ``rdv/scenario/scenarios/``.
"""

from rdv.scenario.agent import AgentParams
from rdv.scenario.loader import (
    SCENARIO_DIR,
    AgentSpec,
    Convergence,
    Scenario,
    SeparationSettings,
    VehicleSpec,
    WorldSettings,
    find_scenario,
    load_scenario,
    parse_scenario,
    shipped_scenarios,
)

__all__ = ["SCENARIO_DIR", "AgentParams", "AgentSpec", "Convergence", "Scenario",
           "SeparationSettings", "VehicleSpec",
           "WorldSettings", "find_scenario", "load_scenario", "parse_scenario",
           "shipped_scenarios"]
