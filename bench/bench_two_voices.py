"""How far a second voice drags the swarm, and how soon it is named: this build against
another (``--baseline SRC``, e.g. /work/main/src before one identity had one voice).

    .venv/bin/python bench/bench_two_voices.py                       # this build, 3 runs
    .venv/bin/python bench/bench_two_voices.py --baseline ../main/src --runs 3

Each run is three real ``rdv up`` runs of ten single integrators (TEN positions, gains 0.3,
real time, mutual TLS, ``--timeout 45`` sim s): two clean ones (how far clean runs differ
is the noise floor: runs in real time are not repeatable), and one in which a thief
holding agent 3's certificate (from the run directory) opens a second session at t ≈ 1 s
beside the real agent 3 and puts beacons on agent 3's key 20 times a second, stamped
0.9 s ahead of the genuine ones and placed ε + 1 m from the others' centroid, moving away
at 1 m/s (tests/integration/deploy/second_voice.py). It prints, per build, the median
over runs of: how far the other nine's meeting point (the mean of their final positions)
moved against the clean run, whether they met (spread ≤ 1 m), and whether rdv up named
agent 3 as speaking with two voices; and the machine's load. (How soon it is named is
measured in wall time by tests/integration/deploy/test_two_voices.py, which prints it.)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
THIEF = REPO / "tests" / "integration" / "deploy" / "second_voice.py"
TEN = [(2.0, 3.0), (27.0, 4.0), (15.0, 28.0), (8.0, 17.0), (22.0, 19.0), (4.0, 26.0),
       (28.0, 27.0), (14.0, 9.0), (19.0, 13.5), (10.5, 22.0)]


def scenario() -> str:
    lines = ['name = "bench-voices"', "dim = 2", "[world]", "dt = 0.01", "speed = 1.0",
             "[convergence]", "delta = 0.1", "hold = 1.0", "timeout = 45.0",
             "[agent_defaults]", 'kind = "single_integrator"', "eps = 1.0", "L = 1",
             "gains = 0.3", "rate = 10.0", "stale = 2.0"]
    for i, (x, y) in enumerate(TEN):
        lines += ["[[agents]]", f"id = {i}", f"position = [{x}, {y}]"]
    return "\n".join(lines) + "\n"


def one_run(tmp: Path, src: Path, tag: str, thief: bool) -> dict:
    """One rdv up run (with or without the thief, who joins once all ten run); its
    summary."""
    env = dict(os.environ, PYTHONPATH=str(src), XDG_RUNTIME_DIR=str(tmp))
    swarm = f"bv-{tag}-{os.getpid()}"
    scn = tmp / "ten.toml"
    scn.write_text(scenario())
    out = tmp / f"{tag}.json"
    log = tmp / f"{tag}.log"
    with log.open("w") as f:
        up = subprocess.Popen([sys.executable, "-m", "rdv", "up", str(scn), "--swarm", swarm,
                               "--no-multicast", "--no-monitor", "--json", str(out)],
                              env=env, stdout=f, stderr=subprocess.STDOUT,
                              start_new_session=True)
    proc = None
    try:
        if thief:
            run_dir = tmp / "rdv" / swarm
            deadline = time.monotonic() + 120
            while "alive 10/10" not in log.read_text(errors="replace"):
                if time.monotonic() > deadline or up.poll() is not None:
                    raise RuntimeError(f"{tag}: the swarm never ran: {log.read_text()[-2000:]}")
                time.sleep(0.1)      # polling a log file, bounded by the deadline
            hub = json.loads((run_dir / "hub.json").read_text())["endpoints"]
            proc = subprocess.Popen([sys.executable, str(THIEF), "--swarm", swarm, "--id", "3",
                                     "--pki", str(run_dir), "--connect", *hub,
                                     "--no-multicast"], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True,
                                    start_new_session=True)
            proc.stdout.readline()
        up.wait(timeout=600)
    finally:
        for p in (proc, up):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=60)
    return json.loads(out.read_text())


def others_meeting_point(s: dict) -> tuple[tuple[float, float], float]:
    """(mean of agents 0-2, 4-9's final positions, their largest spread), m."""
    pts = [s["agents"][str(i)]["final_position"] for i in range(10) if i != 3]
    mean = tuple(sum(p[k] for p in pts) / len(pts) for k in (0, 1))
    spread = max(max(p[k] for p in pts) - min(p[k] for p in pts) for k in (0, 1))
    return mean, spread


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5


def measure(src: Path, runs: int) -> dict:
    moved, noise, met, named = [], [], 0, 0
    for r in range(runs):
        with tempfile.TemporaryDirectory(prefix="rdv-bench-voices-") as d:
            tmp = Path(d)
            clean = one_run(tmp, src, f"clean{r}", thief=False)
            again = one_run(tmp, src, f"again{r}", thief=False)
            stolen = one_run(tmp, src, f"thief{r}", thief=True)
        c, _ = others_meeting_point(clean)
        t, spread = others_meeting_point(stolen)
        moved.append(_dist(t, c))
        noise.append(_dist(others_meeting_point(again)[0], c))
        met += spread <= 1.0
        conflicts = [c["id"] for c in stolen.get("conflicted") or []]
        named += conflicts == [3]
        print(f"  {src}: run {r + 1}: the others' meeting point moved {moved[-1]:.2f} m "
              f"(two clean runs: {noise[-1]:.2f} m apart), spread {spread:.2f} m; named as two "
              f"voices: {conflicts or '-'}", flush=True)
    return {"moved_m": statistics.median(moved), "noise_m": statistics.median(noise),
            "met": met, "named": named, "runs": runs}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another build's src directory (rdv importable from it)")
    args = ap.parse_args()
    builds = [("this build", REPO / "src")]
    if args.baseline is not None:
        builds.append((f"baseline {args.baseline}", args.baseline.resolve()))
    load0 = os.getloadavg()
    results = {name: measure(src, args.runs) for name, src in builds}
    load1 = os.getloadavg()
    print(f"\nten agents, a second voice for agent 3 (beacons 0.9 s ahead, a lure moving "
          f"at 1 m/s), {args.runs} run(s) each; load {load0[0]:.1f} -> {load1[0]:.1f}")
    print(f"  {'build':<34} {'meeting point moved':>20} {'clean vs clean':>15} "
          f"{'the nine met':>13} {'agent 3 named':>14}")
    for name, r in results.items():
        print(f"  {name:<34} {r['moved_m']:>18.2f} m {r['noise_m']:>13.2f} m "
              f"{r['met']:>9}/{r['runs']} {r['named']:>10}/{r['runs']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
