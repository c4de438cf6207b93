"""`rdv sim` and `rdv paper` as a user runs them: real processes, real files."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]


def rdv(*args: str, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rdv", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_json_to_stdout_is_clean_and_complete(tmp_path):
    traj = tmp_path / "t.npz"
    p = rdv("sim", "--agents", "60", "--box", "10", "--eps", "1", "--L", "1", "--seed", "2",
            "--json", "-", "--save-trajectory", str(traj))
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)  # nothing but JSON on stdout
    for key in ("converged", "steps", "Tc_steps", "Tc_time", "dxm_initial", "dxm_max",
                "diameter_final", "dL", "Delta", "meeting_point", "centroid_initial"):
        assert key in s
    assert s["converged"] is True and s["diameter_final"] <= 0.1
    assert "converged" in p.stderr  # the human summary went to stderr
    with np.load(traj) as z:
        assert z["positions_m"].shape[1:] == (60, 2)
        assert z["steps"][-1] == s["steps"]


def test_init_file_and_human_summary(tmp_path):
    X = np.random.default_rng(1).uniform(0, 8, (25, 3))
    np.savetxt(tmp_path / "start.csv", X, delimiter=",")
    out = tmp_path / "s.json"
    p = rdv("sim", "--init", str(tmp_path / "start.csv"), "--eps", "0.5", "--json", str(out))
    assert p.returncode == 0, p.stderr
    assert "25 agents in 3-D" in p.stdout
    s = json.loads(out.read_text())
    np.testing.assert_allclose(s["centroid_initial"], X.mean(axis=0))


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--eps", "-0.5"], "--eps"),
        (["--L", "0"], "--L"),
        (["--init", "/nonexistent/start.npy"], "no such file"),
        (["--init", "{bad}"], "cannot read"),
        (["--init", "{wide}", "--dim", "2"], "--dim is 2"),
        (["--agents", "many"], "invalid int value"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, needle):
    (tmp_path / "bad.csv").write_text("1,2\nthree,4\n")
    np.save(tmp_path / "wide.npy", np.zeros((4, 3)))
    args = [a.replace("{bad}", str(tmp_path / "bad.csv")).replace("{wide}",
            str(tmp_path / "wide.npy")) for a in args]
    p = rdv("sim", *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert needle in lines[0] and "Traceback" not in p.stderr


def test_paper_quick_subset_writes_a_report(tmp_path):
    p = rdv("paper", "fig12", "--quick", "--out", str(tmp_path), "--no-progress")
    assert p.returncode == 0, p.stderr
    report = (tmp_path / "report.md").read_text()
    assert "Fig. 12" in report and "dt = 0.02 s" in report
    assert (tmp_path / "fig12_tc_vs_eps.png").stat().st_size > 1000
    bad = rdv("paper", "fig99")
    assert bad.returncode == 2 and "unknown experiment" in bad.stderr
