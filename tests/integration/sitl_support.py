"""ArduPilot SITL for the integration tests (not a test module): the real ArduPlane,
ArduCopter and ArduRover 4.6.2 with ArduPilot's built-in physics.

Where it is: ``RDV_ARDUPILOT_SITL`` (a directory laid out as ``../shared/sitl``:
``bin/arduplane``, ``bin/arducopter``, ``bin/ardurover``, ``params/*.parm``), else
``../shared/sitl`` beside the project. :data:`SITL_DIR` is None where there is none, and
:data:`requires_sitl` skips a test with a one-line reason (CI has it, and there a skip
fails the run: ``tests/ci_skips.py``). Tests against it have ``sitl`` in their names, so
``pytest -k sitl`` selects them.

:class:`Sitl` is one instance, as a context manager: its own instance number (``-I N``,
chosen free at start, so that concurrent test runs never share ports; held by a lock file
for the instance's life), its own working directory (it writes ``eeprom.bin``, logs and
terrain there), ``--defaults`` from ``params/``, a system id, a home. Its MAVLink ports
are TCP ``5760 + 10·N`` (SERIAL0), ``5762 + 10·N`` (SERIAL1) and ``5763 + 10·N``
(SERIAL2), each a full MAVLink 2 stream (:meth:`Sitl.url`). **It does not start flying
its clock until something connects to SERIAL0**, so the first client should take that
port. It is stopped by its process group at exit (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

__all__ = ["SITL_DIR", "SITL_MISSING", "Sitl", "find_sitl", "requires_sitl"]

ROOT = Path(__file__).resolve().parents[2]
BINARIES = {"plane": "arduplane", "quad": "arducopter", "rover": "ardurover"}
DEFAULTS = {"plane": "plane.parm", "quad": "copter.parm", "rover": "rover.parm"}


def find_sitl() -> tuple[Path | None, str]:
    """(the SITL directory, "") or (None, why there is none)."""
    env = os.environ.get("RDV_ARDUPILOT_SITL")
    where = Path(env) if env else ROOT.parent / "shared" / "sitl"
    origin = "RDV_ARDUPILOT_SITL" if env else "../shared/sitl"
    missing = [f"bin/{b}" for b in BINARIES.values()
               if not os.access(where / "bin" / b, os.X_OK)]
    missing += [f"params/{p}" for p in DEFAULTS.values() if not (where / "params" / p).is_file()]
    if missing:
        return None, (f"needs ArduPilot SITL ({origin} = {where} lacks "
                      f"{', '.join(missing)}; set RDV_ARDUPILOT_SITL to a build)")
    return where.resolve(), ""


SITL_DIR, SITL_MISSING = find_sitl()
requires_sitl = pytest.mark.skipif(SITL_DIR is None, reason=SITL_MISSING or "no SITL")

_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp"))
_INSTANCES = range(1, 200)          # ports 5770..7753 (SERIAL0..2) and 5511..7491 (RC in)


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the test run that started it dies (Linux's
    PR_SET_PDEATHSIG), so a killed test run leaves no SITL behind."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG


def _ports(instance: int) -> tuple[list[int], list[int]]:
    """(TCP, UDP) ports instance N binds."""
    base = 10 * instance
    return [5760 + base, 5762 + base, 5763 + base], [5501 + base]


def _free(instance: int) -> bool:
    tcp, udp = _ports(instance)
    for port, kind in [(p, socket.SOCK_STREAM) for p in tcp] + [(p, socket.SOCK_DGRAM)
                                                                for p in udp]:
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                return False
    return True


class Sitl:
    """One ArduPilot SITL instance (see the module docstring)."""

    def __init__(self, workdir: Path, *, model: str = "plane", sysid: int = 1,
                 home: tuple[float, float, float, float] = (47.397742, 8.545594, 488.0, 90.0),
                 speedup: float = 1.0, params: dict[str, float] | None = None,
                 extra_args: tuple[str, ...] = ()) -> None:
        if SITL_DIR is None:
            raise RuntimeError(SITL_MISSING)
        self.model, self.sysid, self.home, self.speedup = model, sysid, home, speedup
        self.workdir = workdir
        self.params = dict(params or {})
        self.extra_args = extra_args
        self.instance: int | None = None
        self.proc: subprocess.Popen | None = None
        self._lock: int | None = None

    # ------------------------------------------------------------------ ports

    def port(self, serial: int = 0) -> int:
        """SERIALn's TCP port (n = 0, 1, 2)."""
        assert self.instance is not None
        return _ports(self.instance)[0][serial]

    def url(self, serial: int = 0) -> str:
        """SERIALn as a pymavlink connection string."""
        return f"tcp:127.0.0.1:{self.port(serial)}"

    @property
    def log(self) -> str:
        return (self.workdir / "sitl.log").read_text(errors="replace")

    # ------------------------------------------------------------------ life

    def _claim_instance(self) -> int:
        for n in _INSTANCES:
            fd = os.open(_LOCK_DIR / f"rdv-sitl-I{n}.lock", os.O_CREAT | os.O_RDWR, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            if _free(n):
                self._lock = fd
                return n
            os.close(fd)
        raise RuntimeError("no free SITL instance number (ports 5770 and up are taken)")

    def start(self, timeout_s: float = 30.0) -> Sitl:
        assert SITL_DIR is not None
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.instance = self._claim_instance()
        defaults = SITL_DIR / "params" / DEFAULTS[self.model]
        if self.params:
            extra = self.workdir / "extra.parm"
            extra.write_text("".join(f"{k} {v}\n" for k, v in self.params.items()))
            defaults_arg = f"{defaults},{extra}"
        else:
            defaults_arg = str(defaults)
        argv = [str(SITL_DIR / "bin" / BINARIES[self.model]), "--model", self.model,
                "--speedup", repr(self.speedup), "-I", str(self.instance),
                "--sysid", str(self.sysid), "--home", ",".join(repr(x) for x in self.home),
                "--defaults", defaults_arg, *self.extra_args]
        with open(self.workdir / "sitl.log", "wb") as out:
            self.proc = subprocess.Popen(argv, cwd=self.workdir, stdout=out,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True, preexec_fn=_die_with_parent)
        deadline = time.monotonic() + timeout_s
        while not self._listening():
            if self.proc.poll() is not None:
                raise RuntimeError(f"SITL exited ({self.proc.returncode}):\n{self.log[-2000:]}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"SITL not listening on {self.port(0)} in {timeout_s} s")
            time.sleep(0.05)   # polling for its port, bounded by the deadline
        return self

    def _listening(self) -> bool:
        # "bind port N for SERIAL0" in its log: it listens, and a probe connection now would
        # take SERIAL0's one client and start its clock.
        try:
            return f"bind port {self.port(0)} for SERIAL0" in self.log
        except OSError:
            return False

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def __enter__(self) -> Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
