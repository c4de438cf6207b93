"""Real-time factor of ``rdv uav-bridge`` unpaced (``--speed 0``), one bridge and four.

Each bridge is a real process stepping its flight model (JSBSim at 120 Hz by default)
with the inner loops and the full MAVLink output (HEARTBEAT, SYS_STATUS,
GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD at 10 Hz of sim time, GPS and
EXTENDED_SYS_STATE) sent over UDP to a sink that this script drains. The real-time factor
is the bridge's own sim time / wall time of its stepping loop (from ``--stats-json``;
start-up excluded, reported separately). Target: ≥ 50× for one bridge.

    .venv/bin/python bench/bench_uav_bridge.py [--duration 300] [--repeats 3]
        [--backend jsbsim|pointmass] [--bridges 1 4]
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


class Sink:
    """UDP sockets the bridges send to, drained by one thread (counts datagrams)."""

    def __init__(self, n: int) -> None:
        self.socks = []
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            self.socks.append(s)
        self.counts = [0] * n
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def ports(self) -> list[int]:
        return [s.getsockname()[1] for s in self.socks]

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        for i, s in enumerate(self.socks):
            sel.register(s, selectors.EVENT_READ, i)
        while not self._stop.is_set():
            for key, _ in sel.select(0.1):
                s = key.fileobj
                while True:
                    try:
                        s.recv(65535)  # type: ignore[union-attr]
                    except BlockingIOError:
                        break
                    self.counts[key.data] += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for s in self.socks:
            s.close()


def run_batch(n: int, duration_s: float, backend: str, tmp: Path) -> list[dict]:
    """Start n bridges at once; wait for all; return their stats (plus wall incl. start)."""
    sink = Sink(n)
    procs = []
    t0 = time.perf_counter()
    for i, port in enumerate(sink.ports):
        stats = tmp / f"b{i}-{time.monotonic_ns()}.json"
        cmd = [sys.executable, "-m", "rdv", "uav-bridge", "--swarm", "bench", "--id",
               str(i + 1), "--mavlink", f"udpout:127.0.0.1:{port}", "--speed", "0",
               "--duration", str(duration_s), "--backend", backend,
               "--heading-deg", str(90 * i), "--stats-json", str(stats)]
        procs.append((subprocess.Popen(cmd, cwd=tmp, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.PIPE, text=True,
                                       start_new_session=True,
                                       env={**os.environ, "PYTHONPATH": str(REPO)}), stats))
    out = []
    for p, stats in procs:
        _, err = p.communicate(timeout=600)
        if p.returncode != 0:
            raise SystemExit(f"bridge failed ({p.returncode}): {err.strip()}")
        doc = json.loads(stats.read_text())
        doc["wall_with_startup_s"] = time.perf_counter() - t0
        out.append(doc)
    time.sleep(0.2)       # let the sink drain the last datagrams before counting
    for doc, count in zip(out, sink.counts, strict=True):
        doc["datagrams_received"] = count
    sink.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="sim seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backend", choices=["jsbsim", "pointmass"], default="jsbsim")
    ap.add_argument("--bridges", type=int, nargs="+", default=[1, 4])
    args = ap.parse_args(argv)
    print(f"bench_uav_bridge: backend {args.backend}, {args.duration:g} s sim per bridge, "
          f"--speed 0, {args.repeats} repeats, {os.cpu_count()} CPUs")
    print(f"{'bridges':>7}  {'median RTF':>10}  {'min':>7}  {'max':>7}  "
          f"{'aggregate':>9}  {'msgs/sim-s':>10}  {'wall+start':>10}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for n in args.bridges:
            rtfs, aggs, walls, rates = [], [], [], []
            for _ in range(args.repeats):
                docs = run_batch(n, args.duration, args.backend, tmp)
                r = [doc["real_time_factor"] for doc in docs]
                rtfs += r
                aggs.append(sum(r))
                walls.append(max(doc["wall_with_startup_s"] for doc in docs))
                rates += [doc["datagrams_received"] / doc["sim_time_s"] for doc in docs]
            print(f"{n:>7}  {statistics.median(rtfs):>9.1f}x  {min(rtfs):>6.1f}x  "
                  f"{max(rtfs):>6.1f}x  {statistics.median(aggs):>8.1f}x  "
                  f"{statistics.median(rates):>10.1f}  {statistics.median(walls):>9.2f}s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
