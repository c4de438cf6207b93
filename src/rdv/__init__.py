"""nn-rendezvous: nearest-neighbour priority rendezvous for sparsely connected mobile
agents, as networked software."""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    # Looked up on first use only: importlib.metadata costs every process ~2 MB and a few ms.
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("nn-rendezvous")
        except PackageNotFoundError:  # pragma: no cover - running from a bare source tree
            return "0+unknown"
    raise AttributeError(f"module 'rdv' has no attribute {name!r}")
