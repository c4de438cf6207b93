"""Every subcommand, given bad input, says so in one line and exits 2: no traceback, and
nothing left behind (no output file, whole or half-written, no probe, no directory).

Each case runs ``python -m rdv`` as a user would, in a fresh directory holding the
fixtures below, with XDG_DATA_HOME and XDG_RUNTIME_DIR inside it (so nothing lands in
the home directory); the directory's contents after the run must be what they were."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

RDV = [sys.executable, "-m", "rdv"]
BRIDGE = ["uav-bridge", "--swarm", "s", "--mavlink", "udpout:127.0.0.1:14550", "--insecure"]
BAD_SCENARIO = "[[agents]]\nid = 0\nposition = [0.0, 0.0]\neps = -1.0\n"

# (argv, the text the one line must hold). Paths are relative to the case's directory:
# missing/ does not exist, afile is a file, adir a directory, empty.csv empty, bin.toml
# random bytes, bad.toml a scenario with one bad field, junk.npy not an array, nest.toml
# arrays nested deeper than the TOML parser recurses.
CASES: list[tuple[list[str], str]] = [
    # rdv sim
    (["sim", "--agents", "1"], "--agents"),
    (["sim", "--agents", "100000000"], "--agents"),
    (["sim", "--agents", "ten"], "--agents"),
    (["sim", "--eps", "-1"], "--eps"),
    (["sim", "--dt", "0"], "--dt"),
    (["sim", "--dt", "nan"], "--dt"),
    (["sim", "--integrator", "leapfrog"], "--integrator"),
    (["sim", "--json", "missing/x.json"], "--json"),
    (["sim", "--json", "afile/x.json"], "--json"),
    (["sim", "--json", "adir"], "--json"),
    (["sim", "--rrd", "x.txt"], "--rrd"),
    (["sim", "--rrd", "missing/x.rrd"], "--rrd"),
    (["sim", "--save-trajectory", "missing/x.npz"], "--save-trajectory"),
    (["sim", "--init", "empty.csv"], "--init"),
    (["sim", "--init", "junk.npy"], "--init"),
    (["sim", "--init", "adir"], "--init"),
    (["sim", "--init", "missing/x.csv"], "--init"),
    (["sim", "--graph", "missing/g.txt"], "--graph"),
    (["sim", "--scenario", "bin.toml"], "bin.toml"),
    (["sim", "--scenario", "ten", "--eps", "1"], "--eps"),
    (["sim", "--scenario", "nest.toml"], "nest.toml: toml: nested deeper"),
    (["sim", "--agents", "5", "--L", "99999999999999999999"], "--L"),   # numpy's max dimension
    (["sim", "--agents", "99999999999999999999"], "--agents"),
    # rdv paper
    (["paper", "nosuch"], "nosuch"),
    (["paper", "fig1", "--out", "afile/x"], "--out"),
    (["paper", "fig1", "--rrd", "x.txt"], "--rrd"),
    # rdv scenario
    (["scenario", "check", "bad.toml"], "agents[0].eps"),
    (["scenario", "check", "bin.toml"], "bin.toml"),
    (["scenario", "check", "missing/x.toml"], "missing/x.toml"),
    (["scenario", "check", "nest.toml"], "nest.toml: toml: nested deeper"),
    (["scenario"], "ACTION"),
    # rdv up
    (["up", "ten", "--json", "missing/x.json"], "--json"),
    (["up", "ten", "--rrd", "x.txt"], "--rrd"),
    (["up", "bin.toml"], "bin.toml"),
    (["up", "bad.toml"], "agents[0].eps"),
    (["up", "nest.toml"], "nest.toml: toml: nested deeper"),
    (["up", "missing/x.toml"], "missing/x.toml"),
    (["up", "adir"], "adir"),
    (["up", "ten", "--timeout", "-1"], "--timeout"),
    (["up", "ten", "--speed", "fast"], "--speed"),
    (["up", "ten", "--agents", "50-60"], "--agents"),
    # the processes
    (["agent", "--swarm", "bad/name", "--id", "0", "--insecure"], "--swarm"),
    (["agent", "--swarm", "s", "--id", "0", "--eps", "-2", "--insecure"], "--eps"),
    (["agent", "--swarm", "s", "--ids", "5-1", "--insecure"], "--ids"),
    (["agent", "--swarm", "s", "--id", "0", "--scenario", "bin.toml", "--insecure"],
     "bin.toml"),
    (["agent", "--swarm", "s", "--id", "3", "--kind", "fixed_wing", "--mavlink",
      "udpin:127.0.0.1:14550", "--origin", "47.4,8.5", "--launch-alt", "2", "--insecure"],
     "--launch-alt"),
    (["agent", "--swarm", "s", "--id", "0", "--launch", "--insecure"], "--launch"),
    (["world", "--swarm", "s", "--scenario", "missing/x.toml", "--insecure"], "x.toml"),
    (["world", "--swarm", "s", "--scenario", "ten", "--speed", "-1", "--insecure"],
     "--speed"),
    ([*BRIDGE, "--id", "0"], "--id"),
    ([*BRIDGE, "--id", "300"], "--id"),
    ([*BRIDGE, "--id", "1", "--stats-json", "missing/x.json"], "--stats-json"),
    ([*BRIDGE, "--id", "1", "--signing-key", "zz"], "--signing-key"),
    ([*BRIDGE, "--id", "1", "--signing-key-file", "missing/key"], "--signing-key-file"),
    ([*BRIDGE, "--id", "1", "--speed", "-2"], "--speed"),
    (["monitor", "--swarm", "s", "--spawn", "--insecure"], "--spawn"),
    (["monitor", "--swarm", "s", "--rrd", "x.txt", "--insecure"], "--rrd"),
    (["monitor", "--swarm", "s", "--rrd", "missing/x.rrd", "--insecure"], "--rrd"),
    (["monitor", "--swarm", "s", "--stats-json", "afile/x.json", "--insecure"],
     "--stats-json"),
    (["monitor", "--swarm", "s", "--hz", "0", "--insecure"], "--hz"),
    # the tools
    (["netem", "--swarm", "s", "--loss", "2", "--insecure"], "--loss"),
    (["netem", "--swarm", "s", "--insecure"], "nothing to change"),
    # a router that is not there (the client retries for 30 s, then says so in one line)
    (["netem", "--swarm", "s", "--loss", "0.1", "--insecure", "--mode", "client",
      "--no-multicast", "--connect", "tcp/127.0.0.1:9"], "cannot open a Zenoh session"),
    (["status", "--swarm", "bad/name", "--insecure"], "--swarm"),
    (["status", "--swarm", "s", "--json", "missing/x.json", "--insecure"], "--json"),
    (["status", "--swarm", "s", "--wait", "x", "--insecure"], "--wait"),
    (["router", "--listen", "nonsense", "--insecure"], "--listen"),
    (["pki", "init", "afile/ca", "--swarm", "s"], "afile"),
    (["pki", "show", "missing"], "missing"),
    (["nosuchcommand"], "nosuchcommand"),
]


def _fixtures(d: Path) -> None:
    (d / "afile").write_text("x\n")
    (d / "adir").mkdir()
    (d / "empty.csv").write_text("")
    (d / "bin.toml").write_bytes(np.random.default_rng(0).bytes(2000))
    (d / "bad.toml").write_text(BAD_SCENARIO)
    (d / "junk.npy").write_bytes(b"not an array at all")
    (d / "nest.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "data").mkdir()
    (d / "run").mkdir(mode=0o700)


def _snapshot(d: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(d.rglob("*"))}


def _env(d: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(XDG_DATA_HOME=str(d / "data"), XDG_RUNTIME_DIR=str(d / "run"),
               PYTHONWARNINGS="default")
    return env


@pytest.mark.timeout(120)
@pytest.mark.parametrize(("argv", "names"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(tmp_path, argv, names):
    _fixtures(tmp_path)
    before = _snapshot(tmp_path)
    p = subprocess.run([*RDV, *argv], cwd=tmp_path, env=_env(tmp_path), capture_output=True,
                       text=True, timeout=100, stdin=subprocess.DEVNULL)
    lines = p.stderr.splitlines()
    assert p.returncode == 2, (p.returncode, p.stdout[-2000:], p.stderr[-2000:])
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr and names in lines[0], lines[0]
    assert lines[0].startswith("rdv"), lines[0]
    assert _snapshot(tmp_path) == before


# A valid command line for each subcommand (used where the input itself is not the point).
GOOD: dict[str, list[str]] = {
    "sim": ["sim", "--agents", "20"],
    "paper": ["paper", "--list"],
    "scenario": ["scenario", "check", "ten"],
    "uav-bridge": [*BRIDGE, "--id", "1"],
    "agent": ["agent", "--swarm", "s", "--id", "0", "--insecure"],
    "world": ["world", "--swarm", "s", "--scenario", "ten", "--insecure"],
    "up": ["up", "ten", "--no-monitor"],
    "netem": ["netem", "--swarm", "s", "--loss", "0.1", "--insecure"],
    "status": ["status", "--swarm", "s", "--insecure"],
    "monitor": ["monitor", "--swarm", "s", "--insecure"],
    "router": ["router", "--insecure"],
    "pki": ["pki", "show", "adir"],
}


def test_the_tables_cover_every_subcommand():
    from rdv.cli import COMMANDS

    assert set(GOOD) == set(COMMANDS)
    assert {argv[0] for argv, _ in CASES} >= set(COMMANDS)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("command", list(GOOD))
def test_a_closed_stdout_is_one_line_and_exit_2_on_every_command(tmp_path, command):
    """``rdv ... >&-``: refused before anything runs."""
    _fixtures(tmp_path)
    before = _snapshot(tmp_path)
    p = subprocess.run([*RDV, *GOOD[command]], cwd=tmp_path, env=_env(tmp_path),
                       stderr=subprocess.PIPE, text=True, timeout=50,
                       stdin=subprocess.DEVNULL, preexec_fn=lambda: os.close(1))
    lines = p.stderr.splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert lines[0] == f"rdv {command}: error: stdout is closed: nowhere to write the " \
                       "results", lines[0]
    assert _snapshot(tmp_path) == before


@pytest.mark.timeout(120)
@pytest.mark.parametrize("argv", [["sim", "--agents", "50", "--json", "-"],
                                  ["scenario", "schema"], ["paper", "--list"]])
def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path, argv):
    """``rdv ... | head -1``: no BrokenPipeError, nothing on stderr."""
    p = subprocess.Popen([*RDV, *argv], cwd=tmp_path, env=_env(tmp_path),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout is not None and p.stderr is not None
    p.stdout.readline()
    p.stdout.close()                      # as head does after its line
    err = p.stderr.read().decode()
    status = p.wait(timeout=100)
    assert "Traceback" not in err and "Error" not in err, err
    assert status in (0, 1), (status, err)
