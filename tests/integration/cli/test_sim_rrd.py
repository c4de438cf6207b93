"""`rdv sim --rrd` and `rdv paper --rrd`: whole-swarm runs as Rerun recordings, written
in column batches (a 2400 × 1000 run records in seconds), valid and readable."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from swarm_support import RDV, REPO

pytestmark = pytest.mark.integration

RERUN = str(Path(sys.executable).with_name("rerun"))


def rdv(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([*RDV, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout_s)


def verify(path: Path) -> None:
    r = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and "verified without error" in r.stdout + r.stderr, r


@pytest.mark.timeout(120)
def test_sim_rrd_contents(tmp_path):
    from rdv.monitor.rerun_log import read_recording

    rrd = tmp_path / "sim.rrd"
    r = rdv("sim", "--agents", "20", "--max-steps", "200", "--seed", "3", "--rrd", str(rrd),
            "--no-progress", "--save-trajectory", str(tmp_path / "t.npz"),
            "--record-every", "1")
    assert r.returncode == 0, r.stderr
    verify(rrd)
    d = read_recording(rrd)
    traj = np.load(tmp_path / "t.npz")
    pos = d["/map/agents"]["Points2D:positions"]
    assert len(pos) == traj["positions_m"].shape[0] and all(len(p) == 20 for p in pos)
    np.testing.assert_allclose(np.array(pos[-1]), traj["positions_m"][-1], atol=1e-4)
    assert d["/map/agents"]["static:Points2D:labels"][0] == [str(i) for i in range(20)]
    diam = np.array(d["/metrics/diameter"]["Scalars:scalars"]).ravel()
    np.testing.assert_allclose(diam, traj["diameter_m"], rtol=1e-6)
    t = np.array(d["/metrics/diameter"]["sim_time"])
    np.testing.assert_allclose(np.diff(t), float(traj["dt_s"]), atol=1e-9)   # one per step
    assert len(d["/map/trails"]["static:LineStrips2D:strips"][0]) == 20
    assert len(d["/map/eps"]["LineStrips2D:strips"]) == len(pos)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_sim_rrd_2400_agents_1000_steps_records_in_seconds(tmp_path):
    rrd = tmp_path / "big.rrd"
    r = rdv("sim", "--agents", "2400", "--max-steps", "1000", "--rrd", str(rrd),
            "--no-progress", timeout_s=170)
    assert r.returncode == 0, r.stderr
    # It says how long the recording took to write (about 0.5 s on 2 cores; a figure for
    # the README, not a bound for a test on a shared machine).
    assert re.search(r"recording: .* \(([\d.]+) s to write", r.stderr), r.stderr
    verify(rrd)


@pytest.mark.timeout(120)
def test_paper_rrd_writes_the_figure_runs(tmp_path):
    base = tmp_path / "paper.rrd"
    r = rdv("paper", "fig36_39", "--quick", "--out", str(tmp_path / "out"), "--rrd",
            str(base), "--no-progress")
    assert r.returncode == 0, r.stderr
    written = sorted(tmp_path.glob("paper.*.rrd"))
    # FILE.<experiment>-<k>.rrd: one per run of the four car runs behind the figure
    assert [p.name for p in written] == [f"paper.fig36_39-{k}.rrd" for k in range(4)]
    assert all(str(p) in r.stderr for p in written)
    verify(written[0])


@pytest.mark.timeout(60)
def test_bad_rrd_name_is_a_one_line_error(tmp_path):
    r = rdv("sim", "--agents", "3", "--rrd", str(tmp_path / "x.txt"))
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "--rrd" in r.stderr
