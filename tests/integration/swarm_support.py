"""Process and Zenoh helpers for the swarm integration tests (not a test module).

* :class:`Observer` is a Zenoh session in the test process. By default it is the swarm's
  router: it listens on a fresh ``tls/127.0.0.1:PORT`` (multicast off) with mutual TLS
  and the swarm's access control, and the world and the agents connect to it as clients
  with certificates from the test's own PKI (:func:`make_pki`). It records what the
  swarm publishes, and :meth:`Observer.wait_for` blocks on a condition variable (woken
  by each message) until a predicate holds or a deadline.
* :class:`Procs` starts ``rdv`` children under the launcher's own
  :class:`rdv.deploy.supervisor.Supervisor` (each in a process group of its own, logged
  to a file), and stops them by signalling the group.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import psutil

from rdv.comms import keys, pki
from rdv.comms.acl import access_control
from rdv.comms.identity import Identity
from rdv.comms.messages import AgentStatus, Clock, Links, Metrics
from rdv.comms.receive import Rejections, receive
from rdv.comms.security import Security, read_hub
from rdv.comms.session import Bus, SessionOptions, free_tcp_port, loopback_endpoint
from rdv.deploy.supervisor import Supervisor

REPO = Path(__file__).resolve().parents[2]
RDV = [sys.executable, "-m", "rdv"]


DEFAULT_GROUPS: tuple[tuple[int, ...], ...] = (*((i,) for i in range(16)), tuple(range(10)))


def make_pki(directory: Path, swarm: str,
             agent_groups: tuple[tuple[int, ...], ...] = DEFAULT_GROUPS) -> Path:
    """A PKI for one test: a CA, the fixed roles, and one certificate per agent group."""
    pki.init_ca(directory, swarm)
    for role in ("router", "world", "operator", "monitor"):
        pki.issue(directory, Identity(swarm, role))
    for group in agent_groups:
        pki.issue(directory, Identity.agent(swarm, *group))
    return directory


def security_of(pki_dir: Path | None, identity: Identity, agent_groups=None
                ) -> Security | None:
    """The security of ``identity`` from ``pki_dir`` (None: insecure)."""
    if pki_dir is None:
        return None
    acl = (access_control(identity.swarm, agent_groups) if agent_groups is not None
           else None)
    return Security(credentials=pki.load_credentials(pki_dir, identity), identity=identity,
                    access_control=acl)


class Observer:
    """The test's own Zenoh session: the swarm's router (by default) or a client of one,
    and the recorder of what the swarm publishes. ``pki_dir`` None: plain transport (a
    swarm run with --insecure)."""

    def __init__(self, swarm: str, pki_dir: Path | None, mode: str = "router",
                 connect: tuple[str, ...] = (),
                 agent_groups: tuple[tuple[int, ...], ...] = DEFAULT_GROUPS) -> None:
        self.swarm = swarm
        self.pki_dir = pki_dir
        self.cond = threading.Condition()
        self.metrics: list[Metrics] = []
        self.statuses: dict[int, list[AgentStatus]] = {}
        self.links: dict[int, Links] = {}
        self.clock: Clock | None = None
        self.alive: set[int] = set()
        self.ever_alive: set[int] = set()
        self.world_up = False
        self.rejections = Rejections()     # what the observer refused (as every receiver)
        if mode == "router":
            self.port = free_tcp_port()
            self.endpoint = loopback_endpoint(self.port, "tcp" if pki_dir is None else "tls")
            opts = SessionOptions(mode="router", listen=(self.endpoint,), connect=connect,
                                  multicast=False,
                                  security=security_of(pki_dir, Identity(swarm, "router"),
                                                       agent_groups))
        else:
            self.port = 0
            self.endpoint = connect[0]
            opts = SessionOptions(mode=mode, connect=connect, multicast=False,
                                  security=security_of(pki_dir, Identity(swarm, "monitor")))
        self.bus = Bus(opts)
        b = self.bus
        b.subscribe(keys.metrics(swarm), self._on(Metrics, self._metrics))
        b.subscribe(keys.statuses_all(swarm), self._on(AgentStatus, self._status))
        b.subscribe(keys.clock(swarm), self._on(Clock, self._clock))
        b.subscribe(keys.links_all(swarm), self._on(Links, self._links))
        b.subscribe_liveliness(keys.alive_all(swarm), self._alive)
        b.subscribe_liveliness(keys.world_alive(swarm), self._world)

    # -- recording (Zenoh threads)
    def _on(self, cls: type, fn: Callable[[Any], None]) -> Callable[[str, bytes], None]:
        def cb(key: str, payload: bytes) -> None:
            msg = receive(key, payload, cls, self.rejections)
            if msg is None:
                return
            with self.cond:
                fn(msg)
                self.cond.notify_all()
        return cb

    def _metrics(self, m: Metrics) -> None:
        self.metrics.append(m)

    def _status(self, s: AgentStatus) -> None:
        self.statuses.setdefault(s.src, []).append(s)

    def _clock(self, c: Clock) -> None:
        if self.clock is None or c.t >= self.clock.t:
            self.clock = c

    def _links(self, lk: Links) -> None:
        self.links[lk.src] = lk

    def _alive(self, key: str, alive: bool) -> None:
        i = keys.agent_id_from_key(key)
        with self.cond:
            if i is not None:
                if alive:
                    self.alive.add(i)
                    self.ever_alive.add(i)
                else:
                    self.alive.discard(i)
            self.cond.notify_all()

    def _world(self, key: str, alive: bool) -> None:
        with self.cond:
            self.world_up = alive
            self.cond.notify_all()

    # -- waiting (test thread)
    def wait_for(self, pred: Callable[[], Any], timeout_s: float, what: str,
                 procs: Procs | None = None) -> Any:
        """Block until ``pred()`` is truthy (evaluated under the lock) or fail."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while True:
                value = pred()
                if value:
                    return value
                left = deadline - time.monotonic()
                if left <= 0:
                    logs = procs.tail() if procs is not None else ""
                    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}"
                                         f"\n{logs}")
                self.cond.wait(min(left, 0.5))
                if procs is not None:
                    procs.check_running()

    @property
    def t(self) -> float:
        return self.clock.t if self.clock is not None else 0.0

    def last_metrics(self) -> Metrics | None:
        return self.metrics[-1] if self.metrics else None

    def converged(self, delta: float, n: int) -> Metrics | None:
        m = self.last_metrics()
        return m if m is not None and m.alive == n and m.diameter <= delta else None

    def child_args(self) -> list[str]:
        """Flags of a child that joins through this observer, with its credentials."""
        return ["--mode", "client", "--connect", self.endpoint, "--no-multicast",
                *(["--insecure"] if self.pki_dir is None else ["--pki", str(self.pki_dir)])]

    def close(self) -> None:
        self.bus.close()


class Procs:
    """``rdv`` children under a :class:`Supervisor` (own process groups, logs in files)."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.sup = Supervisor(log_dir=tmp, cwd=REPO, term_s=10.0)
        self.expected_dead: set[str] = set()

    @property
    def procs(self) -> dict[str, subprocess.Popen]:
        return {c.name: c.proc for c in self.sup.children}

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        return self.sup.spawn(name, [*RDV, *args]).proc

    def log(self, name: str) -> str:
        return self.sup.log(name)

    def tail(self, n: int = 1500) -> str:
        return "\n".join(f"--- {k} ---\n{self.log(k)[-n:]}" for k in self.procs)

    def check_running(self) -> None:
        for name, p in self.procs.items():
            if name not in self.expected_dead and p.poll() is not None:
                raise AssertionError(f"{name} exited with {p.returncode}\n{self.tail()}")

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        self.expected_dead.add(name)
        self.sup.signal(name, sig)
        self.procs[name].wait(timeout=10)

    def stop_all(self, timeout_s: float = 10.0) -> dict[str, int | None]:
        """SIGTERM every group, wait with a deadline, SIGKILL the rest; exit statuses."""
        self.sup.term_s = timeout_s
        return self.sup.teardown()

    def assert_none_left(self) -> None:
        """No process is left in any group these children led."""
        left = self.sup.left_behind()
        assert not left, f"processes left behind in the groups of {left}"


def descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def alive_pids(pids: list[int]) -> list[int]:
    out = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                out.append(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def scenario_text(positions: list[tuple[float, float]], *, extra: str = "", agent_extra:
                  dict[int, str] | None = None, defaults: str = "") -> str:
    """A scenario TOML with single integrators at ``positions`` (ids 0..N-1)."""
    lines = ['name = "test"', "dim = 2", "[world]", "dt = 0.01", "speed = 0.0",
             "[convergence]", "delta = 0.1", "hold = 1.0", "timeout = 200.0",
             "[agent_defaults]", 'kind = "single_integrator"', "eps = 1.0", "L = 1",
             "gains = 1.0", "rate = 10.0", "stale = 2.0", defaults, extra]
    for i, (x, y) in enumerate(positions):
        lines += ["[[agents]]", f"id = {i}", f"position = [{x}, {y}]"]
        if agent_extra and i in agent_extra:
            lines.append(agent_extra[i])
    return "\n".join(lines) + "\n"


TEN = [(2.0, 3.0), (27.0, 4.0), (15.0, 28.0), (8.0, 17.0), (22.0, 19.0), (4.0, 26.0),
       (28.0, 27.0), (14.0, 9.0), (19.0, 13.5), (10.5, 22.0)]


def wait_hub(run_dir: Path, up: subprocess.Popen, timeout_s: float) -> tuple[str, ...]:
    """The hub endpoints a secure ``rdv up`` records in its local run directory."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        hub = read_hub(run_dir)
        if hub:
            return hub
        assert up.poll() is None, "rdv up exited before its hub was up"
        time.sleep(0.05)       # polling a file for its appearance, bounded by the deadline
    raise AssertionError(f"no hub recorded in {run_dir} within {timeout_s} s")
