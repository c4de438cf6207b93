"""``pip install .`` (not editable) into a fresh virtual environment gives a working
``rdv``: from another directory, ``rdv up ten`` converges, its recording lands in the
recordings directory, and it leaves nothing in the directory it ran in.

The package is built from a copy of its sources (pyproject, README, LICENSE, src/), so
the build leaves nothing in the repository either. The dependencies come from the
machine's package index as for any user (about 90 s on a loaded 2-core machine)."""

from __future__ import annotations

import json
import os
import secrets
import shlex
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A fresh venv with rdv installed from a wheel of the sources; its bin directory."""
    root = tmp_path_factory.mktemp("installed")
    src = root / "src-copy"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, src / name)
    shutil.copytree(REPO / "src", src / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    bin_dir = env_dir / "bin"
    p = subprocess.run([str(bin_dir / "python"), "-m", "pip", "install", "-q", str(src)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return bin_dir


def _env(tmp: Path, bin_dir: Path) -> dict[str, str]:
    """A user's shell: the venv not activated (its bin not on PATH), no display, and the
    XDG directories inside the test's own directory."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if Path(sys.executable).parent != Path(p))
    env.update(XDG_DATA_HOME=str(tmp / "data"), XDG_RUNTIME_DIR=str(tmp / "run"))
    (tmp / "run").mkdir(mode=0o700, exist_ok=True)
    return env


@pytest.mark.timeout(1500)
def test_pip_install_then_rdv_up_ten_from_another_directory(installed, tmp_path):
    bin_dir = installed
    rdv = str(bin_dir / "rdv")
    env = _env(tmp_path, bin_dir)
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()

    # The installed distribution, not the repository's sources.
    p = subprocess.run([str(bin_dir / "python"), "-c", "import rdv, sys; "
                        "print(rdv.__file__); print(rdv.__version__)"], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    where, ver = p.stdout.split()
    assert Path(where).is_relative_to(bin_dir.parent), where
    assert (Path(where).parent / "py.typed").is_file()
    p = subprocess.run([str(bin_dir / "python"), "-m", "rdv", "--version"], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout == f"rdv {ver}\n", p.stdout + p.stderr

    # rdv up ten, headless: the summary as JSON on stdout, the recording in the
    # recordings directory; nothing written where it ran.
    swarm = f"inst-{secrets.token_hex(4)}"
    p = subprocess.run([rdv, "up", "ten", "--swarm", swarm, "--no-multicast", "--json", "-"],
                       cwd=cwd, env=env, capture_output=True, text=True, timeout=600,
                       start_new_session=True)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    s = json.loads(p.stdout)                       # nothing but the JSON on stdout
    assert s["converged"] and s["alive"] == 10 and s["swarm"] == swarm
    rrd = tmp_path / "data" / "rdv" / "recordings" / f"{swarm}.rrd"
    assert s["recording"] == str(rrd) and rrd.stat().st_size > 0
    assert list(cwd.iterdir()) == []

    # Quiet by default: the launcher's own lines and the progress, not the children's INFO.
    err = p.stderr
    assert "Traceback" not in err
    assert not [ln for ln in err.splitlines() if " INFO " in ln], err[-3000:]
    assert err.count("waiting for the world's first metrics") <= 1
    assert "rdv up: CONVERGED at" in err and "CONVERGED (converged)" not in err
    # The command it prints to open the recording works as typed (no activated venv).
    opener = shlex.split(err.split("open it with: ", 1)[1].splitlines()[0])
    assert opener[-1] == str(rrd) and Path(opener[0]).is_absolute()
    v = subprocess.run([*opener[:-1], "--version"], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=120)
    assert v.returncode == 0 and "rerun" in v.stdout.lower(), v.stdout + v.stderr
    assert list(cwd.iterdir()) == []
