"""The fixed-wing agent's two ArduPlane interfaces side by side: Tc, spread, command rate.

Both fly the shipped ``aircraft`` scenario (four aircraft 4-6 km apart) through `rdv up`,
with the bridges in the ArduPlane personality, and differ only in the control key
``interface``:

* ``reposition``: the orbit centre to loiter about as MAV_CMD_DO_REPOSITION (radius R,
  counter-clockwise), re-sent at 1 Hz of vehicle time; speed and altitude once by the
  guided change commands. ArduPlane latches it: if the companion stops, it loiters there.
* ``attitude``: the bank of eqs. 61-64 as SET_ATTITUDE_TARGET (roll only) at 20 Hz; the
  same speed and altitude commands. ArduPlane drops it 3 s after the last one.

Printed per interface: the median over repeats of Tc (sim s, the start of the held orbit
criterion), the final spread (the smallest circle holding every aircraft, m; converged
when ≤ R + δ), the command rate (per second of vehicle time in GUIDED, and per aircraft),
how many runs converged, and how many were degraded (``rdv up``'s rule).

    .venv/bin/python bench/bench_fixed_wing_interfaces.py [--repeats 3] [--backend pointmass]
        [--speed 8] [--timeout 1800]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "src" / "rdv" / "scenario" / "scenarios" / "aircraft.toml"
INTERFACES = ("reposition", "attitude")


def scenario_text(interface: str, backend: str) -> str:
    """The shipped scenario with the interface (and flight model) set."""
    text = SCENARIO.read_text()
    doc = tomllib.loads(text)
    assert "interface" not in doc["agent_defaults"].get("control", {})
    text = text.replace("[agent_defaults.control]\n",
                        f'[agent_defaults.control]\ninterface = "{interface}"\n', 1)
    return text.replace('aircraft = "c172x"\n', f'aircraft = "c172x"\nbackend = "{backend}"\n', 1)


def run_once(interface: str, backend: str, speed: float, timeout_s: float, tmp: Path,
             k: int) -> dict:
    scn = tmp / f"aircraft-{interface}-{k}.toml"
    scn.write_text(scenario_text(interface, backend))
    out = tmp / f"summary-{interface}-{k}.json"
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "rdv", "up", str(scn), "--no-monitor",
                        "--no-multicast", "--speed", str(speed), "--timeout", str(timeout_s),
                        "--json", str(out)], cwd=tmp, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(REPO / "src")},
                       timeout=timeout_s / speed * 3 + 300)
    if not out.exists():
        raise SystemExit(f"rdv up failed ({p.returncode}): {p.stdout[-2000:]}{p.stderr[-2000:]}")
    s = json.loads(out.read_text())
    air = s["aircraft"]["aircraft"]
    rates = [a["command_rate_hz"] for a in air.values() if a["command_rate_hz"] is not None]
    return {"converged": s["converged"], "Tc_s": s["Tc_s"],
            "spread_m": s["orbit"]["spread_m"] if s["orbit"] else None,
            "limit_m": s["orbit"]["limit_m"] if s["orbit"] else None,
            "rate_hz": statistics.median(rates) if rates else None,
            "refused": sum(a["refused"] for a in air.values()),
            "failsafes": sum(a["failsafe_entries"] for a in air.values()),
            "degraded": bool(s["degraded"]), "why": s["degraded"],
            "wall_s": time.monotonic() - t0}


def _med(values: list) -> str:
    vals = [v for v in values if v is not None]
    return f"{statistics.median(vals):.1f}" if vals else "-"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backend", choices=["pointmass", "jsbsim"], default="pointmass")
    ap.add_argument("--speed", type=float, default=8.0)
    ap.add_argument("--timeout", type=float, default=1800.0, help="sim seconds per run")
    args = ap.parse_args(argv)
    print(f"bench_fixed_wing_interfaces: scenario aircraft (4 c172x), {args.backend}, "
          f"speed {args.speed:g}x, {args.repeats} repeats, {os.cpu_count()} CPUs")
    results: dict[str, list[dict]] = {i: [] for i in INTERFACES}
    with tempfile.TemporaryDirectory() as d:
        for k in range(args.repeats):             # interleaved, so load hits both alike
            for interface in INTERFACES:
                r = run_once(interface, args.backend, args.speed, args.timeout, Path(d), k)
                results[interface].append(r)
                print(f"  {interface:<10} run {k + 1}: converged {r['converged']}, Tc "
                      f"{r['Tc_s']}, spread {r['spread_m']:.0f} m, {r['rate_hz']:.2f} Hz, "
                      f"{r['failsafes']} failsafes, {r['refused']} refused, degraded "
                      f"{r['why'] or 'no'}, {r['wall_s']:.0f} s wall", flush=True)
    print(f"{'interface':<11} {'converged':>9} {'median Tc s':>11} {'spread m':>9} "
          f"{'limit m':>8} {'cmd Hz':>7} {'refused':>7} {'failsafes':>9} {'degraded':>8}")
    for interface, rs in results.items():
        print(f"{interface:<11} {sum(r['converged'] for r in rs):>6}/{len(rs):<2} "
              f"{_med([r['Tc_s'] for r in rs]):>11} {_med([r['spread_m'] for r in rs]):>9} "
              f"{_med([r['limit_m'] for r in rs]):>8} {_med([r['rate_hz'] for r in rs]):>7} "
              f"{sum(r['refused'] for r in rs):>7} {sum(r['failsafes'] for r in rs):>9} "
              f"{sum(r['degraded'] for r in rs):>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
