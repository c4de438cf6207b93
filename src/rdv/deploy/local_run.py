"""The credentials of one ``rdv up`` on this machine: a fresh CA per run, one certificate
per process, kept in the swarm's private run directory and removed at exit.

``LocalRun(swarm, agent_groups)`` (a context manager) makes the directory
(:func:`rdv.comms.security.local_run_dir`, mode 0700), a CA, and the certificates of the
router (the one server certificate, naming loopback: :mod:`rdv.comms.pki`), the world,
the operator, the monitor role (the launcher, the monitor and the vehicle bridges share
it: they only read) and each agent process (one group of agent ids per process). Then it
deletes the CA's key: nobody can issue another identity for this run. It records the hub
endpoint once known (:meth:`record_hub`), which is how ``rdv netem``, ``rdv status`` and
``rdv monitor --swarm S`` on this machine find the run without flags. At exit the
directory goes. A second ``rdv up`` of the same swarm on the same machine is refused
while the first runs; a directory left by a launcher that was killed is cleared.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path

from rdv.comms import pki
from rdv.comms.config import ConfigError
from rdv.comms.identity import Identity, credentials_in
from rdv.comms.security import (
    HUB_FILE,
    Security,
    local_run_dir,
    read_hub,
    write_hub,
)

__all__ = ["LocalRun"]

_FIXED_ROLES = ("router", "world", "operator", "monitor")


class LocalRun:
    """A run's private PKI directory (see the module docstring)."""

    def __init__(self, swarm: str, agent_groups: Iterable[Sequence[int]]) -> None:
        self.swarm = swarm
        self.dir = local_run_dir(swarm)
        self.agent_groups = [tuple(sorted(g)) for g in agent_groups]
        self._made = False

    def __enter__(self) -> LocalRun:
        if self.dir.exists():
            if read_hub(self.dir) is not None:
                raise ConfigError("--swarm", f"swarm {self.swarm!r} is already running on this "
                                  f"machine ({self.dir}); give another --swarm")
            shutil.rmtree(self.dir)          # left by a launcher that was killed
        self.dir.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        pki.private_dir(self.dir.parent)
        pki.private_dir(self.dir)
        self._made = True
        write_hub(self.dir, [], os.getpid())   # claims the swarm name on this machine
        pki.init_ca(self.dir, self.swarm)
        for role in _FIXED_ROLES:
            pki.issue(self.dir, Identity(self.swarm, role))
        for group in self.agent_groups:
            pki.issue(self.dir, Identity.agent(self.swarm, *group))
        (self.dir / pki.CA_KEY).unlink()       # the run's identities are all issued
        return self

    def security(self, role: str = "monitor") -> Security:
        ident = Identity(self.swarm, role)
        return Security(credentials=credentials_in(self.dir, ident), identity=ident)

    def record_hub(self, endpoints: Sequence[str]) -> None:
        write_hub(self.dir, endpoints, os.getpid())

    def __exit__(self, *exc: object) -> None:
        if self._made:
            shutil.rmtree(self.dir, ignore_errors=True)

    @property
    def hub_file(self) -> Path:
        return self.dir / HUB_FILE
