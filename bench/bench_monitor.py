"""Does ``rdv monitor`` keep up with 200 agents at 10 Hz? Its CPU use and lag (medians).

A load generator in this process publishes, over real Zenoh on loopback, what a swarm of
``--agents`` agents publishes: per agent a beacon, links and a command at ``--rate`` Hz
(their keys, their encoded messages), a status at 2 Hz; and the world's clock (10 Hz)
and metrics (4 Hz). The agents move on shrinking circles and use 2 neighbours each. The
monitor is the real ``rdv monitor`` process (recording to a file, 10 Hz frames); its
``--stats-json`` gives:

* CPU: the monitor process's CPU time / wall time (1.0 = one core);
* lag: beacon publish → pulled by the monitor for a frame (wall clock; the monitor pulls
  what Zenoh buffered once per frame, so this includes waiting for the frame, ≤ 100 ms
  at 10 Hz), median and p99 per frame, then medians over frames; and publish → drawn
  (logged to Rerun) in a frame;
* frames behind: frames that finished after the next one was due.

"Keeps up" means: the monitor draws its frames at 10 Hz (>= 90 % of them) with at most
5 % late, and the lag stays flat (the last quarter's median is not above the first's by
more than a frame period). The share of published messages the monitor took is printed
too: the generator sends each tick's 600 messages in one burst from one process, and
Zenoh drops some of a burst that overflows its queues (real agents publish from their
own processes); the monitor needs only the newest per key. The figures depend on the
machine's load (printed). A synthetic publisher is used instead of 200 agent processes,
which this 2-core machine cannot run at 10 Hz.

    .venv/bin/python bench/bench_monitor.py [--agents 200] [--rate 10] [--duration 20]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rdv.comms import codec, keys
from rdv.comms.impairment import ImpairmentConfig
from rdv.comms.messages import (
    WORLD_ID,
    AgentStatus,
    Beacon,
    Clock,
    Command,
    Links,
    Metrics,
    Rejections,
)
from rdv.comms.session import (
    CONTROL,
    Bus,
    SessionOptions,
    free_tcp_port,
    loopback_endpoint,
)

REPO = Path(__file__).resolve().parents[1]


def publish(bus: Bus, swarm: str, n: int, rate: float, duration_s: float) -> dict:
    """Publish the swarm's traffic for ``duration_s`` wall seconds (sim time = wall)."""
    pubs = {}
    for i in range(n):
        pubs[i] = (bus.publisher(keys.beacon(swarm, i)), bus.publisher(keys.links(swarm, i)),
                   bus.publisher(keys.cmd(swarm, i), CONTROL),
                   bus.publisher(keys.status(swarm, i)))
    clock = bus.publisher(keys.clock(swarm), CONTROL)
    metrics = bus.publisher(keys.metrics(swarm))
    imp = ImpairmentConfig(loss=0.1)
    period = 1.0 / rate
    t0 = time.monotonic()
    tick = 0
    sent = 0
    late = 0
    while True:
        t = tick * period
        due = t0 + t
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)        # pacing the load generator (not a synchronisation)
        elif now - due > period:
            late += 1
        if t >= duration_s:
            break
        r = 20.0 * math.exp(-t / 30.0)
        positions = []
        for i in range(n):
            a = 2.0 * math.pi * i / n + 0.1 * t
            pos = (r * math.cos(a), r * math.sin(a))
            vel = (-0.1 * r * math.sin(a), 0.1 * r * math.cos(a))
            positions.append(pos)
            b, lk, c, st = pubs[i]
            b.put(codec.encode(Beacon(src=i, seq=tick, t=t, kind="single_integrator",
                                      position=pos, velocity=vel, heading=None,
                                      wall_ns=time.time_ns())))
            lk.put(codec.encode(Links(src=i, seq=tick, t=t, neighbours=((i + 1) % n,
                                                                         (i + 2) % n),
                                      guidance=(-pos[0] / 20.0, -pos[1] / 20.0))))
            c.put(codec.encode(Command(src=i, seq=tick, t=t, kind="single_integrator",
                                       u=vel, next_t=t + period)))
            sent += 3
            if tick % max(1, round(rate / 2)) == 0:
                st.put(codec.encode(AgentStatus(
                    src=i, seq=tick, t=t, kind="single_integrator", sent=tick,
                    received=tick * 9, dropped_loss=tick, dropped_range=0, rejected=0,
                    outdated=0, expired=0, missed_beacons=0, missed_odometry=0,
                    table=((i + 1) % n, (i + 2) % n),
                    neighbours=((i + 1) % n,), latency_p50_ms=1.0, latency_p99_ms=2.0,
                    impairment=imp, netem_nonce=0, final=False, rejections=Rejections(),
                    stale_s=2.0, rate_hz=rate)))
                sent += 1
        clock.put(codec.encode(Clock(src=WORLD_ID, seq=tick, t=t, tick=tick, dt=period,
                                     speed=1.0, rate=1.0, wall_ns=time.time_ns())))
        if tick % max(1, round(rate / 4)) == 0:
            metrics.put(codec.encode(Metrics(
                src=WORLD_ID, seq=tick, t=t, alive=n, ids=tuple(range(n)),
                positions=tuple(positions), travelled=tuple(0.0 for _ in range(n)),
                diameter=2 * r, dxm=r / 10, eps=1.0, rejected=Rejections())))
        sent += 2
        tick += 1
    return {"messages_sent": sent, "publisher_late_ticks": late, "ticks": tick}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", type=int, default=200)
    ap.add_argument("--rate", type=float, default=10.0, help="beacon/links/cmd rate, Hz")
    ap.add_argument("--duration", type=float, default=20.0, help="wall seconds of load")
    args = ap.parse_args()
    swarm = f"bench-mon-{os.getpid()}"
    port = free_tcp_port()
    with tempfile.TemporaryDirectory() as tmp:
        stats_path = Path(tmp) / "stats.json"
        rrd = Path(tmp) / "bench.rrd"
        log = (Path(tmp) / "monitor.log").open("w+")
        mon = subprocess.Popen(
            [sys.executable, "-m", "rdv", "monitor", "--swarm", swarm, "--rrd", str(rrd),
             "--listen", loopback_endpoint(port), "--no-multicast", "--stats-json",
             str(stats_path)],
            cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + 60
        while "watching swarm" not in Path(log.name).read_text():
            if time.monotonic() > deadline or mon.poll() is not None:
                print(Path(log.name).read_text())
                mon.kill()
                return 1
            time.sleep(0.05)   # polling the monitor's log for readiness, with a deadline
        bus = Bus(SessionOptions(connect=(loopback_endpoint(port),), multicast=False))
        deadline = time.monotonic() + 30
        while bus.peer_count() == 0:
            if time.monotonic() > deadline:
                print("the load generator did not reach the monitor")
                return 1
            time.sleep(0.05)   # polling for the Zenoh link, with a deadline
        time.sleep(3.0)        # warm-up: the monitor's subscriptions reach the publisher
        t_pub = time.monotonic()
        try:
            pub = publish(bus, swarm, args.agents, args.rate, args.duration)
        finally:
            pub_wall = time.monotonic() - t_pub
            time.sleep(1.0)    # let the last messages arrive before stopping the monitor
            bus.close()
            os.killpg(mon.pid, signal.SIGTERM)
        mon.wait(timeout=60)
        stats = json.loads(stats_path.read_text())
        rrd_mb = rrd.stat().st_size / 1e6 if rrd.exists() else 0.0
    first = stats["lag_ms_p50_first_quarter"]
    last = stats["lag_ms_p50_last_quarter"]
    due = args.duration * 10.0           # frames with agents in them, at 10 Hz
    kept_up = (first is not None and last is not None and last - first <= 1000.0 / 10
               and stats["frames"] >= 0.9 * due
               and stats["frames_behind"] <= 0.05 * stats["frames"])
    msgs_per_s = pub["messages_sent"] / args.duration
    print(f"rdv monitor, {args.agents} agents at {args.rate:g} Hz (beacon + links + cmd each; "
          f"status 2 Hz; clock, metrics), {args.duration:g} s, {os.cpu_count()} CPUs, load "
          f"avg {os.getloadavg()[0]:.1f}")
    print(f"  published {pub['messages_sent']} messages ({msgs_per_s:.0f}/s; publisher late "
          f"ticks {pub['publisher_late_ticks']}/{pub['ticks']}, {pub_wall:.1f} s wall); monitor "
          f"took {stats['messages']} ({100 * stats['messages'] / pub['messages_sent']:.1f} %, "
          f"{stats['bad_messages']} bad), drew {stats['frames']} frames with agents in them "
          f"({due:.0f} due at 10 Hz over the {args.duration:g} s of load)")
    print(f"  monitor CPU: {100 * stats['cpu_fraction']:.1f} % of one core over its whole run "
          f"({stats['cpu_s']:.1f} s CPU / {stats['wall_s']:.1f} s wall); frame work median "
          f"{stats['frame_cpu_ms_p50']:.2f} ms CPU per frame")
    print(f"  lag, beacon publish -> pulled for a frame: median {stats['lag_ms_p50']:.1f}"
          f" ms, p99 {stats['lag_ms_p99']:.1f} ms (medians over frames); first quarter median "
          f"{first:.1f} ms, last quarter {last:.1f} ms")
    print(f"  lag, beacon publish -> drawn in a frame: median {stats['shown_lag_ms_p50']:.1f} "
          f"ms (both include waiting for the next 10 Hz frame)")
    print(f"  frames behind schedule: {stats['frames_behind']}; recording {rrd_mb:.1f} MB")
    print(f"  keeps up: {'YES' if kept_up else 'NO'}")
    return 0 if kept_up else 1


if __name__ == "__main__":
    sys.exit(main())
