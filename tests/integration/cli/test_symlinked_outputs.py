"""Outputs are written whole and never through a symlink: each output path below is a real
symlink to a victim file before the command runs; the command replaces the link with its
own regular file (a recording that ``rerun rrd verify`` accepts), and the victim is
byte for byte what it was. Certificates are never written over anything: a symlink where
one would go is refused, and its target is left alone too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

RDV = [sys.executable, "-m", "rdv"]
RERUN = str(Path(sys.executable).with_name("rerun"))
VICTIM = b"a file the user cares about\n"


def _links(d: Path, *names: str) -> Path:
    victim = d / "victim.txt"
    victim.write_bytes(VICTIM)
    for name in names:
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).symlink_to(victim.resolve())
    return victim


def _env(d: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(XDG_DATA_HOME=str(d / "data"), XDG_RUNTIME_DIR=str(d / "run"))
    (d / "run").mkdir(mode=0o700, exist_ok=True)
    return env


def _replaced(path: Path) -> None:
    assert path.is_file() and not path.is_symlink(), path
    assert not list(path.parent.glob(f".{path.name}.*")), "a temporary file was left"


def _verified(rrd: Path) -> None:
    r = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.timeout(180)
def test_rdv_sim_replaces_symlinks_at_every_output(tmp_path):
    victim = _links(tmp_path, "run.rrd", "run.json", "run.npz")
    p = subprocess.run([*RDV, "sim", "--agents", "20", "--max-steps", "50", "--rrd", "run.rrd",
                        "--json", "run.json", "--save-trajectory", "run.npz", "--no-progress"],
                       cwd=tmp_path, env=_env(tmp_path), capture_output=True, text=True,
                       timeout=150)
    assert p.returncode == 0, p.stderr[-2000:]
    assert victim.read_bytes() == VICTIM
    for name in ("run.rrd", "run.json", "run.npz"):
        _replaced(tmp_path / name)
    _verified(tmp_path / "run.rrd")
    assert json.loads((tmp_path / "run.json").read_text())["n_agents"] == 20
    assert np.load(tmp_path / "run.npz")["positions_m"].shape[1] == 20


@pytest.mark.timeout(240)
def test_rdv_up_and_its_monitor_replace_symlinks(tmp_path):
    """The recording is the monitor's (a child of rdv up), written by Rerun itself."""
    victim = _links(tmp_path, "up.rrd", "up.json")
    p = subprocess.run([*RDV, "up", "ten", "--swarm", f"sym-{os.getpid()}", "--no-multicast",
                        "--rrd", "up.rrd", "--json", "up.json", "-q"], cwd=tmp_path,
                       env=_env(tmp_path), capture_output=True, text=True, timeout=220,
                       start_new_session=True)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    assert victim.read_bytes() == VICTIM
    _replaced(tmp_path / "up.rrd")
    _replaced(tmp_path / "up.json")
    _verified(tmp_path / "up.rrd")
    assert json.loads((tmp_path / "up.json").read_text())["converged"]


@pytest.mark.timeout(240)
def test_rdv_paper_replaces_symlinks_at_its_report_and_figures(tmp_path):
    victim = _links(tmp_path, "out/report.md", "out/fig25_saturation.png")
    p = subprocess.run([*RDV, "paper", "fig25", "--quick", "--out", "out"], cwd=tmp_path,
                       env=_env(tmp_path), capture_output=True, text=True, timeout=220)
    assert p.returncode == 0, p.stderr[-2000:]
    assert victim.read_bytes() == VICTIM
    _replaced(tmp_path / "out" / "report.md")
    _replaced(tmp_path / "out" / "fig25_saturation.png")
    assert (tmp_path / "out" / "fig25_saturation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Fig. 25" in (tmp_path / "out" / "report.md").read_text()


@pytest.mark.timeout(120)
def test_pki_files_are_never_written_through_a_symlink(tmp_path):
    victim = _links(tmp_path, "ca/ca.crt")
    env = _env(tmp_path)
    p = subprocess.run([*RDV, "pki", "init", "ca", "--swarm", "s"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "ca/ca.crt: exists already" in p.stderr, p.stderr
    assert victim.read_bytes() == VICTIM
    assert sorted(x.name for x in (tmp_path / "ca").iterdir()) == ["ca.crt"]   # no key left
    p = subprocess.run([*RDV, "pki", "init", "pki", "--swarm", "s"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    (tmp_path / "pki" / "agent-3.crt").symlink_to(victim.resolve())
    p = subprocess.run([*RDV, "pki", "issue", "pki", "--role", "agent", "--ids", "3"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "agent-3.crt: exists already" in p.stderr, p.stderr
    assert victim.read_bytes() == VICTIM
    assert not list((tmp_path / "pki").glob(".*")), "a temporary file was left"
