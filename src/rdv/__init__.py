"""nn-rendezvous: nearest-neighbour priority rendezvous for sparsely connected mobile
agents, as networked software."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("nn-rendezvous")
except PackageNotFoundError:  # pragma: no cover
    __version__ = "0+unknown"
