"""nn-rendezvous: nearest-neighbour priority rendezvous for sparsely connected mobile
agents, as networked software.

The Python API (:mod:`rdv.api`) is available from the package itself: ``rdv.simulate``,
``rdv.simulate_scenario``, ``rdv.load_scenario``, ``rdv.read_trajectory``,
``rdv.read_recording``, ``rdv.reproduce_paper``, and their types. The command line is
``rdv`` (or ``python -m rdv``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["ConfigError", "Recording", "Scenario", "SettingsWarning", "SimConfig",
           "SimResult", "StepInfo", "Trajectory", "__version__", "load_scenario",
           "read_recording", "read_trajectory", "reproduce_paper", "save_recording",
           "save_trajectory", "simulate", "simulate_scenario"]


def __getattr__(name: str) -> Any:
    # Looked up on first use only: every process imports this package, and neither the
    # API (numpy, scipy, the simulator) nor importlib.metadata (~2 MB, a few ms) is free.
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("nn-rendezvous")
        except PackageNotFoundError:  # pragma: no cover - running from a bare source tree
            return "0+unknown"
    if name in __all__:
        from rdv import api

        return getattr(api, name)
    raise AttributeError(f"module 'rdv' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
