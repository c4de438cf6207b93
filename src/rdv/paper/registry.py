"""Every experiment of ``rdv paper``, in report order: sections II-III, section V, then
the experiments beyond the paper (bodies with a size, cars with a real steering stop)."""

from __future__ import annotations

from rdv.paper import beyond, sec2_3, sec5
from rdv.paper.framework import registry

__all__ = ["EXPERIMENTS", "PREAMBLE"]

EXPERIMENTS = registry(sec2_3.EXPERIMENTS, sec5.EXPERIMENTS, beyond.EXPERIMENTS)

# The report's header states the choices the paper leaves open.
PREAMBLE = sec2_3.CHOICES
