"""Where a command's results go: output paths checked before anything runs, files written
whole or not at all, and ``-`` for stdout.

* :func:`check_output_path`: the file can be written (its directory is made if missing),
  or a :class:`~rdv.comms.config.ConfigError` naming the flag, so that a run never ends in
  an error about where its results go;
* :func:`atomic_file`: a temporary path beside the target to write (by whatever writes
  files: numpy, matplotlib, Rerun), which then replaces the target, so a reader (or a
  crash) never sees half a file, and a symlink at the target is replaced, never followed
  (nothing is ever written through it); :func:`write_text_atomic` writes text so;
* :func:`write_json`: a JSON document to a path, or to stdout for ``-``;
* :func:`default_recording`: where ``rdv up`` and ``rdv monitor`` record a swarm when not
  told (``$XDG_DATA_HOME/rdv/recordings/<swarm>.rrd``, ``~/.local/share/...`` by default;
  never the current directory);
* :func:`viewer_command`: the command that opens a recording, as it can be typed in any
  shell (the ``rerun`` next to this interpreter, or ``python -m rerun``: the viewer ships
  with the package, but its directory need not be on the PATH).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shlex
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rdv.comms.config import ConfigError

__all__ = ["STDOUT", "atomic_file", "check_output_dir", "check_output_path", "default_recording",
           "recordings_dir", "rerun_program", "temporary_beside", "umask", "viewer_command",
           "write_json", "write_text_atomic"]

STDOUT = "-"


def check_output_path(path: str | Path, flag: str, *, suffix: str | None = None,
                      stdout_ok: bool = False, make_parents: bool = False) -> Path | None:
    """``path`` as a file this process can write (None for ``-`` when ``stdout_ok``).

    ConfigError (naming ``flag``) when the path is a directory, has the wrong ``suffix``,
    or its directory is missing (made instead with ``make_parents``) or cannot be written
    (checked by creating, then removing, a temporary file there). Nothing is left behind:
    a typo in a directory name is an error, not a new directory."""
    if stdout_ok and str(path) == STDOUT:
        return None
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise ConfigError(flag, f"the file must end in {suffix}, got {p}")
    if p.is_dir():
        raise ConfigError(flag, f"{p} is a directory; give a file name")
    parent = p.parent
    if not parent.is_dir() and (parent.exists() or not make_parents):
        first = _first_file(parent)
        raise ConfigError(flag, f"cannot write {p}: " + (
            f"{first} is not a directory" if first.exists() else
            f"no such directory: {parent}"))
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(flag, f"cannot write {p}: {_first_file(parent)} is not a "
                          "directory") from None
    except OSError as err:
        raise ConfigError(flag, f"cannot make the directory {parent} "
                          f"({err.strerror or err})") from None
    if p.exists() and not os.access(p, os.W_OK):
        raise ConfigError(flag, f"cannot write {p} (permission denied)")
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{p.name}.", suffix=".probe")
    except OSError as err:
        raise ConfigError(flag, f"cannot write in {parent} ({err.strerror or err})") from None
    os.close(fd)
    os.unlink(probe)
    return p


def check_output_dir(path: str | Path, flag: str) -> Path:
    """``path`` as a directory this process can write in (made if missing), or ConfigError
    naming ``flag``."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(flag, f"cannot make the directory {p}: {_first_file(p)} is not a "
                          "directory") from None
    except OSError as err:
        raise ConfigError(flag, f"cannot make the directory {p} ({err.strerror or err})") from None
    check_output_path(p / "report", flag)
    return p


def recordings_dir() -> Path:
    """The one place recordings go unless a command is given a file:
    ``$XDG_DATA_HOME/rdv/recordings`` (``~/.local/share/rdv/recordings`` when unset)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "rdv" / "recordings"


def default_recording(swarm: str) -> Path:
    """A swarm's recording in :func:`recordings_dir` (``<swarm>.rrd``)."""
    return recordings_dir() / f"{swarm}.rrd"


def rerun_program() -> list[str]:
    """The Rerun viewer's command: the ``rerun`` script the package installed next to this
    interpreter, else this interpreter's ``-m rerun`` (both absolute)."""
    exe = Path(sys.executable).with_name("rerun")
    if exe.is_file() and os.access(exe, os.X_OK):
        return [str(exe)]
    return [sys.executable, "-m", "rerun"]


def viewer_command(recording: str | Path) -> str:
    """A shell command that opens ``recording`` (a file or a viewer URL) in the Rerun
    viewer, wherever it is typed."""
    return shlex.join([*rerun_program(), str(recording)])


def _first_file(path: Path) -> Path:
    """The first ancestor of ``path`` (itself included) that exists and is not a directory."""
    for p in reversed((path, *path.parents)):
        if p.exists() and not p.is_dir():
            return p
    return path


def temporary_beside(path: Path) -> Path:
    """A fresh name in ``path``'s directory for writing it before :func:`os.replace`."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    os.close(fd)
    return Path(tmp)


@functools.cache
def umask() -> int:
    """This process's file mode creation mask (read once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_file(path: str | Path, mode: int = 0o666) -> Iterator[Path]:
    """A fresh temporary path beside ``path`` for the caller to write; when the block ends
    without an error it becomes ``path`` by one rename (``mode`` less the umask), else it
    is removed. A symlink at ``path`` is replaced by the file, never followed: whatever it
    pointed at stays as it was."""
    path = Path(path)
    tmp = temporary_beside(path)
    try:
        yield tmp
        os.chmod(tmp, mode & ~umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text_atomic(path: Path, text: str, mode: int = 0o666) -> None:
    """Write ``text`` to ``path`` whole or not at all (:func:`atomic_file`)."""
    with atomic_file(path, mode) as tmp:
        tmp.write_text(text)


def write_json(doc: Any, target: str | Path) -> None:
    """``doc`` as indented JSON to the file ``target``, or to stdout for ``-``."""
    text = json.dumps(doc, indent=2, ensure_ascii=False) + "\n"
    if str(target) == STDOUT:
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        write_text_atomic(Path(target), text)
