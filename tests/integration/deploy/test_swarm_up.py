"""`rdv up` end to end: real processes, real Zenoh on loopback (explicit endpoints,
multicast off), a fresh swarm name and port per run.

Convergence (in the default star around a router child, and in a peer mesh),
impairment (faster than real time), late join, SIGINT teardown, a bad scenario file and
a hub port that is taken.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import Delaunay
from swarm_support import RDV, REPO, TEN, alive_pids, descendants, scenario_text

pytestmark = pytest.mark.integration


def up(tmp_path: Path, scenario: str | Path, *args: str, timeout_s: float = 150.0
       ) -> tuple[int, str, dict | None]:
    """Run ``rdv up -v`` to completion (own session); return (status, output, summary).
    With -v the children's INFO lines are in the output too."""
    out = tmp_path / "summary.json"
    log = tmp_path / "up.log"
    with log.open("w") as f:
        p = subprocess.Popen([*RDV, "up", str(scenario), "--no-multicast", "--no-monitor", "-v",
                              "--json", str(out), *args], cwd=REPO, stdout=f,
                             stderr=subprocess.STDOUT, start_new_session=True)
        try:
            p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
            raise AssertionError(f"rdv up did not finish in {timeout_s} s\n"
                                 f"{log.read_text()[-4000:]}") from None
    text = log.read_text()
    summary = json.loads(out.read_text()) if out.exists() else None
    return p.returncode, text, summary


def assert_meeting_point_in_hull(summary: dict) -> None:
    init = np.array([a["initial_position"] for a in summary["agents"].values()
                     if a["present_at_end"]])
    mp = np.array(summary["meeting_point"])
    assert Delaunay(init).find_simplex(mp[None, :])[0] >= 0, (mp, init)
    assert summary["meeting_point_in_initial_hull"] is True


@pytest.mark.timeout(180)
def test_ten_agents_converge_inside_their_initial_hull(tmp_path):
    status, text, s = up(tmp_path, "ten")
    assert status == 0, text[-4000:]
    assert s["converged"] and s["reason"] == "converged"
    assert s["alive"] == 10 and s["diameter_m"] <= s["delta_m"]
    assert_meeting_point_in_hull(s)
    finals = [np.array(a["final_position"]) for a in s["agents"].values()]
    assert max(np.linalg.norm(p - np.array(s["meeting_point"])) for p in finals) <= 0.1
    for i, a in s["agents"].items():
        assert a["exit_code"] == 0 and a["final_status"], (i, a)
        assert a["travelled_m"] > 1.0
        assert a["sent"] > 10 and a["dropped"] == 0 and a["rejected"] == 0
        # Lockstep on loopback: nothing lost on the way, and a re-sent odometry (the
        # world waiting for a command) is the same message, not a gap. Unless an agent
        # stalled past the lockstep deadline (a loaded machine): the world then steps on
        # without it, and its odometry piles up.
        if "sent no command within" not in text:
            assert a["missed_beacons"] == 0 and a["missed_odometry"] == 0, (i, a, text[-3000:])
        # all-to-all on a perfect channel: it heard about 9 beacons for each it sent
        assert 8.0 * a["sent"] <= a["received"] <= 9.0 * a["sent"] + 9 * 3, (i, a)
    assert "CONVERGED" in text and "[world]" in text and "[agent 3]" in text


@pytest.mark.timeout(180)
def test_thirty_percent_loss_and_half_a_second_delay_faster_than_real_time(tmp_path):
    scn = tmp_path / "impaired.toml"
    scn.write_text(scenario_text(TEN, defaults="stale = 3.0", extra=(
        "[impairment]\nloss = 0.3\ndelay = 0.5\njitter = 0.05\nseed = 3\n")).replace(
        "stale = 2.0\n", "").replace("gains = 1.0", "gains = 0.5"))
    status, text, s = up(tmp_path, scn, "--speed", "4", "--timeout", "150")
    assert status == 0, text[-4000:]
    assert s["converged"] and s["alive"] == 10
    assert_meeting_point_in_hull(s)
    tot = s["totals"]
    assert tot["received"] > 5000
    assert 0.27 <= tot["loss_fraction"] <= 0.33, tot          # 30 % loss, per link, seeded
    # --speed 4 was asked for and honoured: the clock ran faster than real time, and at
    # times at more than twice it (a world that ignored --speed never passes 1x). How
    # close to 4x a machine comes is bench_runtime's to measure, not a test's: at load 38
    # the median progress line said 1.95x.
    rates = [float(r) for r in re.findall(r"\(([\d.]+)x\)", text)]
    assert s["speed"] == 4.0 and rates and max(rates) > 2.0, rates
    assert s["time_s"] > s["run_wall_s"], s


@pytest.mark.timeout(180)
def test_late_joiner_joins_at_its_time_and_the_swarm_converges_with_it(tmp_path):
    scn = tmp_path / "late.toml"
    scn.write_text(scenario_text(TEN, agent_extra={9: "join_at = 4.0"}))
    status, text, s = up(tmp_path, scn)
    assert status == 0, text[-4000:]
    assert s["converged"] and s["alive"] == 10
    joined = re.search(r"t=([\d.]+) s: agent 9 joined", text)
    assert joined and abs(float(joined.group(1)) - 4.0) < 0.02, text[-3000:]
    late = s["agents"]["9"]
    assert late["present_at_end"] and late["travelled_m"] > 1.0
    assert_meeting_point_in_hull(s)


@pytest.mark.timeout(120)
def test_sigint_tears_everything_down_within_5_s(tmp_path):
    log = tmp_path / "up.log"
    # With the monitor (the default), recording into tmp_path: it is torn down too.
    p = subprocess.Popen([*RDV, "up", "ten", "--no-multicast", "-v", "--speed", "0.5",
                          "--timeout", "1000", "--rrd", str(tmp_path / "up.rrd")],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        assert p.stdout is not None
        for line in p.stdout:
            lines.append(line)
            if sum("up in swarm" in x for x in lines) >= 10 and "alive 10/10" in line:
                ready.set()
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert ready.wait(90), "".join(lines)[-3000:]
        kids = descendants(p.pid)
        groups = {os.getpgid(k.pid) for k in kids} - {os.getpgid(p.pid)}
        assert len(kids) >= 11 and groups, kids            # world + 10 agents, own group
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        status = p.wait(timeout=10)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    reader.join(timeout=5)
    log.write_text("".join(lines))
    assert took < 5.0, took
    assert status == 130, "".join(lines)[-2000:]
    assert alive_pids([k.pid for k in kids]) == []
    for g in groups:
        with pytest.raises(ProcessLookupError):
            os.killpg(g, 0)
    assert "interrupted" in "".join(lines)


@pytest.mark.timeout(60)
def test_bad_scenario_is_one_line_naming_the_field_and_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario_text(TEN[:3]).replace("eps = 1.0", "eps = -1.0"))
    p = subprocess.run([*RDV, "up", str(bad), "--no-multicast"], cwd=REPO, capture_output=True,
                       text=True, timeout=50)
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1, p.stderr
    assert err[0].startswith("rdv up: error: ") and str(bad) in err[0]
    assert re.search(r"agent_defaults\.eps: must be ≥ 0", err[0]), err[0]
    assert p.stdout == ""
    typo = tmp_path / "typo.toml"
    typo.write_text(scenario_text(TEN[:3]).replace("[world]", "[wrold]"))
    p = subprocess.run([*RDV, "up", str(typo)], cwd=REPO, capture_output=True, text=True,
                       timeout=50)
    assert p.returncode == 2 and "wrold" in p.stderr and str(typo) in p.stderr


@pytest.mark.timeout(120)
def test_ten_agents_converge_in_a_peer_mesh_too(tmp_path):
    """Insecure only: peers are linked around any router, so no access control holds."""
    status, text, s = up(tmp_path, "ten", "--topology", "mesh", "--insecure")
    assert status == 0, text[-4000:]
    assert s["converged"] and s["alive"] == 10
    assert "(mesh)" in text and "[router]" not in text
    assert text.startswith("rdv up: INSECURE")
    for i, a in s["agents"].items():
        assert a["exit_code"] == 0 and a["final_status"], (i, a)
        assert 8.0 * a["sent"] <= a["received"] <= 9.0 * a["sent"] + 9 * 3, (i, a)


@pytest.mark.timeout(60)
def test_a_taken_hub_port_is_one_line_naming_listen_and_exit_2():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        ep = f"tls/127.0.0.1:{taken.getsockname()[1]}"
        p = subprocess.run([*RDV, "up", "ten", "--no-multicast", "--no-monitor", "--listen", ep],
                           cwd=REPO, capture_output=True, text=True, timeout=50)
    assert p.returncode == 2, p.stdout + p.stderr
    assert p.stderr.strip() == f"rdv up: error: --listen: cannot listen on {ep}: " \
                               "Address already in use", p.stderr
    assert p.stdout == ""
