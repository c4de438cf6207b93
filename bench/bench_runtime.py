"""Benchmark of the runtime: agent processes over Zenoh, in real time, on this machine.

    .venv/bin/python bench/bench_runtime.py              # the full ladder
    .venv/bin/python bench/bench_runtime.py --quick      # 10 and 30 agents, 100 per process
    .venv/bin/python bench/bench_runtime.py --json out.json
    .venv/bin/python bench/bench_runtime.py --ladder 10,30,50 --skip-big --topology star,mesh
    .venv/bin/python bench/bench_runtime.py --ladder 10,30,50 --skip-big --security secure,insecure

Each run is one ``rdv up`` of a generated scenario (single integrators, ε = 1 m, L = 1,
gains 1, 10 Hz beacons, uniform in a 40 m square as in ``thirty.toml``). Every agent
subscribes to every beacon (``agent/*/beacon``), so the beacons are all-to-all whatever
L is: each agent hears N − 1 beacons per beacon period. The bench itself is a Zenoh peer
of the swarm (it connects to ``rdv up``'s hub) that records the world's clock and the
agents' status messages, and it samples the ``rdv up`` process tree with psutil.

1. **One process per agent, ``--speed 1`` (real time)**, for N in a ladder (10, 30, 50,
   80, 120, ...), stopping at the first size that does not keep real time. Per run:
   converged and Tc (sim s); the sim/wall ratio over the steady state and the world's
   own measured ``Clock.rate`` (median, min); how far the agents lag behind the world's
   clock (world t − the t of their status, p95); CPU % of one core and RSS MB per agent
   process (median and max over processes; CPU over the steady state, RSS its peak);
   beacon latency, publish → neighbour table, wall clock: the median over agents of each
   agent's median reported p50 / p99 (one report per status period, 0.5 s), and the
   worst agent's p99; what the median agent missed (from its status counters): beacons
   lost before its receive path, % of those sent to it, and odometry per sim second; and
   the CPU of the world and of the star's router.
   With ``--topology star,mesh`` every ladder size runs in both of ``rdv up``'s hub
   layouts, one after the other, and the report adds their ratios (mesh / star) per N.
   With ``--security secure,insecure`` every size runs secure (the default: mutual TLS,
   the router's access control, rdv up's fresh CA) and with ``--insecure``, one after
   the other, and the report adds secure / insecure ratios per N (the cost of security).
   A mesh runs insecure only (rdv up refuses a secure mesh).
2. **Several agents per process** (``rdv up --per-process P``): N = 100, 200, 500, ...
   in real time while it holds, then in lockstep (``--speed 0``, as fast as the agents
   allow), to find the largest swarm that converges here.

"Keeps real time" means: converged, the world's clock ran at ≥ 0.95× real time (median
Clock.rate over the steady state), the agents' p95 lag behind the world's clock is at
most 0.3 s (three beacon periods), and the agents kept their rate: the median agent sent
≥ 0.9 × its 10 Hz beacons per sim second (a starved agent skips control periods while
the world's clock still keeps time). The steady state starts at sim t = ``--warmup`` and
ends with the stop decision; runs hold the converged state ``--hold`` sim seconds, so
the window includes all-to-all beaconing after convergence too.

The machine is shared: each row records the 1-min load average at start and end and the
machine's busy share not due to this run (``other``, % of all cores, from psutil's CPU
times minus this run's process tree). Ctrl-C or SIGTERM stops the current run (``rdv up``
tears its children down) and prints what was measured so far. ``rdv up`` runs with
``--no-monitor``: the Rerun monitor is not part of what is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import psutil

from rdv.comms import codec, keys, pki
from rdv.comms.identity import Identity
from rdv.comms.messages import AgentStatus, Clock
from rdv.comms.security import Security
from rdv.comms.session import Bus, SessionOptions, free_tcp_port, loopback_endpoint

REPO = Path(__file__).resolve().parents[1]

RDV = [sys.executable, "-m", "rdv"]
BOX_M = 40.0
RT_RATE_MIN = 0.95
RT_LAG_MAX_S = 0.3
BEACON_RATE_HZ = 10.0
RT_BEACON_MIN = 0.9            # fraction of BEACON_RATE_HZ the median agent must send
TARGET_RT_N = 50
TARGET_RSS_MB = 60.0
TARGET_P99_MS = 20.0
TARGET_P99_N = 30
TARGET_SECURITY_CPU = 1.15      # secure / insecure CPU per agent process, at most


def log(text: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def scenario_toml(n: int, *, hold_s: float, timeout_s: float, seed: int) -> str:
    """N single integrators uniform in the 40 m square (the thirty.toml layout)."""
    return "\n".join([
        f'name = "bench{n}"',
        f'description = "bench_runtime: {n} single integrators in a {BOX_M:g} m square"',
        "dim = 2",
        "[world]",
        "dt = 0.01",
        "speed = 0.0",
        "lockstep_deadline = 30.0   # wall s: a busy multi-agent process is slow, not gone",
        "start_timeout = 600.0      # wall s: hundreds of processes take a while to start",
        "[convergence]",
        "delta = 0.1",
        f"hold = {hold_s!r}",
        f"timeout = {timeout_s!r}",
        "[agent_defaults]",
        'kind = "single_integrator"',
        "eps = 1.0",
        "L = 1",
        "gains = 1.0",
        f"rate = {BEACON_RATE_HZ!r}",
        "stale = 2.0",
        "[random_agents]",
        f"count = {n}",
        f"box = {BOX_M!r}",
        f"seed = {seed}",
    ]) + "\n"


# --------------------------------------------------------------------------- observing


class Recorder:
    """The bench's Zenoh peer: the world's clock and every agent's status."""

    def __init__(self, swarm: str, endpoint: str, run_dir: Path | None) -> None:
        self.lock = threading.Lock()
        self.clock: Clock | None = None
        self.clocks: list[tuple[float, float, float]] = []   # (wall, t, rate)
        self.statuses: list[tuple[float, AgentStatus, float]] = []  # (wall, s, world t)
        self.final_wall: float | None = None
        self.bad = 0
        security = None
        if run_dir is not None:      # a secure run: the run's own monitor certificate
            ident = Identity(swarm, "monitor")
            security = Security(pki.load_credentials(run_dir, ident), ident)
        self.bus = Bus(SessionOptions(mode="client" if security else "peer",
                                      connect=(endpoint,), multicast=False, security=security))
        self.bus.subscribe(keys.clock(swarm), self._on_clock)
        self.bus.subscribe(keys.statuses_all(swarm), self._on_status)

    def _on_clock(self, key: str, payload: bytes) -> None:
        try:
            c = codec.decode(payload, Clock)
        except codec.DecodeError:
            self.bad += 1
            return
        now = time.monotonic()
        with self.lock:
            if self.clock is None or c.t >= self.clock.t:
                self.clock = c
            self.clocks.append((now, c.t, c.rate))

    def _on_status(self, key: str, payload: bytes) -> None:
        try:
            s = codec.decode(payload, AgentStatus)
        except codec.DecodeError:
            self.bad += 1
            return
        now = time.monotonic()
        with self.lock:
            if s.final and self.final_wall is None:
                self.final_wall = now
            self.statuses.append((now, s, self.clock.t if self.clock else 0.0))

    @property
    def t(self) -> float:
        with self.lock:
            return self.clock.t if self.clock is not None else 0.0

    def close(self) -> None:
        self.bus.close()


@dataclass
class Sample:
    wall: float
    t: float
    cpu: dict[int, float]          # pid -> user + system CPU seconds
    rss: dict[int, float]          # pid -> RSS bytes
    role: dict[int, str]           # pid -> "agent" / "world" / "router" / "up" / "other"
    sys_busy: float                # machine-wide busy CPU seconds (all cores)
    own_cpu: float = 0.0           # the bench process's own CPU seconds
    uss: dict[int, float] = field(default_factory=dict)   # pid -> USS bytes (one sample)
    pss: dict[int, float] = field(default_factory=dict)   # pid -> PSS bytes (one sample)


def _tree(up: psutil.Process) -> list[psutil.Process]:
    try:
        return [up, *up.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


_ROLES = ("agent", "world", "router")     # rdv subcommands the bench tells apart


def _role(p: psutil.Process, up_pid: int) -> str | None:
    if p.pid == up_pid:
        return "up"
    try:
        cmd = p.cmdline()
    except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
        return None
    if "rdv" in cmd:
        k = cmd.index("rdv")
        if k + 1 < len(cmd) and cmd[k + 1] in _ROLES:
            return cmd[k + 1]
    return "other"


def _busy_seconds() -> float:
    """Machine-wide busy CPU seconds (steal and guest time excluded)."""
    ct = psutil.cpu_times()
    return sum(getattr(ct, f, 0.0) for f in ("user", "nice", "system", "irq", "softirq"))


_SELF = psutil.Process()


def sample(up: psutil.Process, t: float, roles: dict[int, str], seen: dict[int, psutil.Process],
           full_memory: bool = False) -> Sample:
    """CPU times and RSS of the rdv up tree (and USS/PSS of its agents if full_memory)."""
    own = _SELF.cpu_times()
    s = Sample(time.monotonic(), t, {}, {}, {}, _busy_seconds(), own.user + own.system)
    for p in _tree(up):
        r = roles.get(p.pid)
        if r is None or r == "other":
            # "other" is not final: a child seen between fork and exec still has
            # rdv up's command line (one agent of 50 was missed that way).
            r = _role(p, up.pid)
            if r is None:
                continue
            roles[p.pid] = r
            seen[p.pid] = p
        try:
            with p.oneshot():
                ct = p.cpu_times()
                s.cpu[p.pid] = ct.user + ct.system
                s.rss[p.pid] = float(p.memory_info().rss)
            s.role[p.pid] = r
            if full_memory and r == "agent":
                mf = p.memory_full_info()
                s.uss[p.pid], s.pss[p.pid] = float(mf.uss), float(mf.pss)
        except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
            pass
    return s


# --------------------------------------------------------------------------- one run


@dataclass
class RunResult:
    n: int
    per_process: int
    speed: float
    topology: str = "star"
    security: str = "secure"
    processes: int = 0
    converged: bool = False
    reason: str = ""
    tc_s: float | None = None
    time_s: float = 0.0
    run_wall_s: float | None = None
    wall_s: float = 0.0
    startup_wall_s: float | None = None
    sim_per_wall: float | None = None
    rate_median: float | None = None
    rate_min: float | None = None
    lag_p95_s: float | None = None
    lag_max_s: float | None = None
    beacons_per_s: float | None = None
    missed_odometry_per_s: float | None = None
    missed_beacons_pct: float | None = None
    cpu_med: float | None = None
    cpu_max: float | None = None
    rss_med_mb: float | None = None
    rss_max_mb: float | None = None
    uss_med_mb: float | None = None
    pss_med_mb: float | None = None
    world_cpu: float | None = None
    router_cpu: float | None = None     # the star's hub (None in a mesh)
    total_cpu: float | None = None
    other_busy_pct: float | None = None
    bench_cpu: float | None = None
    p50_ms: float | None = None
    p99_ms: float | None = None
    p99_worst_ms: float | None = None
    load_start: float = 0.0
    load_end: float = 0.0
    slips: int | None = None
    realtime: bool = False
    errors: list[str] = field(default_factory=list)

    @property
    def mode(self) -> str:
        return "lockstep" if self.speed == 0 else f"{self.speed:g}x"


def _median(xs: list[float]) -> float | None:
    return float(statistics.median(xs)) if xs else None


def _grep_slips(text: str) -> int | None:
    for line in text.splitlines():
        if "the clock slipped" in line:
            try:
                return int(line.split("the clock slipped", 1)[1].split()[0])
            except (ValueError, IndexError):
                return None
    return 0


def run_one(n: int, per_process: int, speed: float, *, timeout_s: float, hold_s: float,
            warmup_s: float, wall_budget_s: float, seed: int, workdir: Path,
            topology: str = "star", security: str = "secure") -> RunResult:
    """One ``rdv up`` run, observed; everything it started is gone when this returns."""
    res = RunResult(n=n, per_process=per_process, speed=speed, topology=topology,
                    security=security,
                    processes=-(-n // per_process), load_start=os.getloadavg()[0])
    tag = (f"n{n}-p{per_process}-{'lock' if speed == 0 else f's{speed:g}'}-{topology}-"
           f"{security}-{int(time.time())}")
    scen = workdir / f"{tag}.toml"
    scen.write_text(scenario_toml(n, hold_s=hold_s, timeout_s=timeout_s, seed=seed))
    summary_path = workdir / f"{tag}.json"
    log_path = workdir / f"{tag}.log"
    port = free_tcp_port()
    secure = security == "secure"
    endpoint = loopback_endpoint(port, "tls" if secure else "tcp")
    swarm = f"bench-{tag}"
    runtime = workdir / "runtime"           # rdv up's private run directory lives here
    runtime.mkdir(mode=0o700, exist_ok=True)
    argv = [*RDV, "up", str(scen), "--swarm", swarm, "--speed", repr(speed), "--timeout",
            repr(timeout_s), "--json", str(summary_path), "--per-process", str(per_process),
            "--listen", endpoint, "--no-multicast", "--no-monitor", "--topology", topology,
            *([] if secure else ["--insecure"])]
    log(f"N = {n} ({res.processes} agent process{'es' if res.processes > 1 else ''}, "
        f"{per_process}/process), {res.mode}, {topology}, {security}: starting (load "
        f"{res.load_start:.2f}; log {log_path})")
    t0 = time.monotonic()
    logf = log_path.open("w")
    proc = subprocess.Popen(argv, cwd=REPO, stdin=subprocess.DEVNULL, stdout=logf,
                            stderr=subprocess.STDOUT, start_new_session=True,
                            env=dict(os.environ, XDG_RUNTIME_DIR=str(runtime)))
    logf.close()
    up = psutil.Process(proc.pid)
    roles: dict[int, str] = {}
    seen: dict[int, psutil.Process] = {}
    samples: list[Sample] = []
    rec: Recorder | None = None
    interrupted = False
    try:
        # rdv up prints its first line once its session (the hub) is listening.
        while rec is None:
            if proc.poll() is not None:
                res.errors.append(f"rdv up exited early ({proc.returncode})")
                break
            if "rdv up: scenario" in log_path.read_text(errors="replace"):
                rec = Recorder(swarm, endpoint, runtime / "rdv" / swarm if secure else None)
                break
            if time.monotonic() - t0 > 60.0:
                res.errors.append("rdv up did not start its session within 60 s")
                break
            time.sleep(0.1)   # polling a log file for a line, with a deadline
        last_progress = 0.0
        t_started = None
        full_memory_done = False
        deadline = t0 + wall_budget_s
        while rec is not None and proc.poll() is None:
            t = rec.t
            if t > 0.0 and t_started is None:
                t_started = time.monotonic()
                res.startup_wall_s = t_started - t0
                log(f"  N = {n}: clock started after {res.startup_wall_s:.1f} s wall")
            # USS/PSS (reads smaps: costly) once, a few sim seconds into the steady state.
            full = not full_memory_done and t >= warmup_s + 3.0
            samples.append(sample(up, t, roles, seen, full_memory=full))
            full_memory_done = full_memory_done or full
            now = time.monotonic()
            if now - last_progress >= 5.0:
                last_progress = now
                with rec.lock:
                    rate = rec.clock.rate if rec.clock else 0.0
                    heard = len({s.src for _, s, _ in rec.statuses[-4 * n:]})
                agents = sum(1 for r in samples[-1].role.values() if r == "agent")
                log(f"  N = {n}: wall {now - t0:6.1f} s  sim t {t:6.2f} s  rate {rate:4.2f}x  "
                    f"agent procs {agents}/{res.processes}  statuses from {heard}  "
                    f"load {os.getloadavg()[0]:.2f}")
            if now > deadline:
                res.errors.append(f"wall budget {wall_budget_s:.0f} s exceeded")
                log(f"  N = {n}: wall budget exceeded: stopping rdv up")
                break
            proc_wait(proc, 1.0)
    except KeyboardInterrupt:
        interrupted = True
        res.errors.append("interrupted")
    finally:
        stop_up(proc, seen)
        if rec is not None:
            rec.close()
    res.wall_s = time.monotonic() - t0
    res.load_end = os.getloadavg()[0]
    text = log_path.read_text(errors="replace")
    res.slips = _grep_slips(text)
    if "Traceback" in text:
        res.errors.append("a traceback in the log")
    if summary_path.exists():
        summ = json.loads(summary_path.read_text())
        res.converged = bool(summ["converged"])
        res.reason = summ["reason"]
        res.tc_s = summ["Tc_s"]
        res.time_s = summ["time_s"]
        res.run_wall_s = summ["run_wall_s"]
    else:
        res.reason = "no summary (rdv up did not finish)"
    if rec is not None:
        analyse(res, rec, samples, warmup_s)
    res.realtime = bool(speed == 1.0 and res.converged and res.rate_median is not None
                        and res.rate_median >= RT_RATE_MIN and res.lag_p95_s is not None
                        and res.lag_p95_s <= RT_LAG_MAX_S and res.beacons_per_s is not None
                        and res.beacons_per_s >= RT_BEACON_MIN * BEACON_RATE_HZ)
    log(f"  N = {n}: {'converged' if res.converged else 'NOT converged'} ({res.reason}), "
        f"{res.wall_s:.0f} s wall" + (f"; real time {'held' if res.realtime else 'NOT held'}"
                                      if speed == 1.0 else "")
        + (f"; {'; '.join(res.errors)}" if res.errors else ""))
    if interrupted:
        raise KeyboardInterrupt
    return res


def proc_wait(proc: subprocess.Popen, timeout: float) -> None:
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass


def stop_up(proc: subprocess.Popen, seen: dict[int, psutil.Process]) -> None:
    """SIGINT rdv up (it tears its children down), then make sure nothing is left."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=5.0)
    # Children of rdv up that outlived it (they also exit on their parent's death).
    left = []
    for p in seen.values():
        try:
            if p.pid != proc.pid and p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                left.append(p)
        except psutil.NoSuchProcess:
            pass
    if left:
        _, alive = psutil.wait_procs(left, timeout=5.0)
        for p in alive:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass


def analyse(res: RunResult, rec: Recorder, samples: list[Sample], warmup_s: float) -> None:
    with rec.lock:
        clocks = list(rec.clocks)
        statuses = list(rec.statuses)
        final_wall = rec.final_wall
    end_wall = final_wall if final_wall is not None else float("inf")
    # Steady state: sim t ≥ warmup, before the first final status (the teardown).
    win_clock = [c for c in clocks if c[1] >= warmup_s and c[0] < end_wall]
    if len(win_clock) >= 2:
        (w0, t0, _), (w1, t1, _) = win_clock[0], win_clock[-1]
        res.sim_per_wall = (t1 - t0) / (w1 - w0) if w1 > w0 else None
        rates = [c[2] for c in win_clock[1:]]
        res.rate_median = _median(rates)
        res.rate_min = min(rates) if rates else None
    steady = [(w, s, wt) for w, s, wt in statuses if not s.final and s.t >= warmup_s
              and w < end_wall]
    lags = [max(0.0, wt - s.t) for _, s, wt in steady]
    if lags:
        res.lag_p95_s = float(np.percentile(lags, 95))
        res.lag_max_s = max(lags)
    per_agent: dict[int, list[AgentStatus]] = {}
    for _, s, _ in steady:
        per_agent.setdefault(s.src, []).append(s)
    p50s, p99s, rates_b, missed, lost = [], [], [], [], []
    for lst in per_agent.values():
        a50 = [s.latency_p50_ms for s in lst if s.latency_p50_ms is not None]
        a99 = [s.latency_p99_ms for s in lst if s.latency_p99_ms is not None]
        if a50:
            p50s.append(statistics.median(a50))
        if a99:
            p99s.append(statistics.median(a99))
        lst.sort(key=lambda s: s.t)
        if len(lst) >= 2 and lst[-1].t > lst[0].t:
            span = lst[-1].t - lst[0].t
            rates_b.append((lst[-1].sent - lst[0].sent) / span)
            missed.append((lst[-1].missed_odometry - lst[0].missed_odometry) / span)
            gone = lst[-1].missed_beacons - lst[0].missed_beacons
            heard = lst[-1].received - lst[0].received + gone
            if heard > 0:
                lost.append(100.0 * gone / heard)
    res.p50_ms = _median(p50s)
    res.p99_ms = _median(p99s)
    res.p99_worst_ms = max(p99s) if p99s else None
    res.beacons_per_s = _median(rates_b)
    res.missed_odometry_per_s = _median(missed)
    res.missed_beacons_pct = _median(lost)
    win = [s for s in samples if s.t >= warmup_s and s.wall < end_wall]
    if len(win) < 2:
        win = [s for s in samples if s.wall < end_wall] or samples
    if len(win) >= 2:
        a, b = win[0], win[-1]
        dw = b.wall - a.wall
        # Per process, between its first and last sample in the window (some leave early).
        first: dict[int, Sample] = {}
        last: dict[int, Sample] = {}
        for s in win:
            for pid in s.cpu:
                first.setdefault(pid, s)
                last[pid] = s
        cpu = {pid: 100.0 * (last[pid].cpu[pid] - first[pid].cpu[pid])
               / (last[pid].wall - first[pid].wall)
               for pid in first if last[pid].wall - first[pid].wall >= 0.5 * dw}
        def cpu_of(role: str) -> list[float]:
            return [v for pid, v in cpu.items() if last[pid].role.get(pid) == role]

        agent_cpu, world_cpu, router_cpu = cpu_of("agent"), cpu_of("world"), cpu_of("router")
        res.cpu_med = _median(agent_cpu)
        res.cpu_max = max(agent_cpu) if agent_cpu else None
        res.world_cpu = world_cpu[0] if world_cpu else None
        res.router_cpu = router_cpu[0] if router_cpu else None
        res.total_cpu = sum(cpu.values())
        ncpu = os.cpu_count() or 1
        machine = 100.0 * (b.sys_busy - a.sys_busy) / dw / ncpu
        res.bench_cpu = 100.0 * (b.own_cpu - a.own_cpu) / dw
        res.other_busy_pct = max(0.0, machine - (res.total_cpu + res.bench_cpu) / ncpu)
    rss: dict[int, float] = {}
    for s in win:
        for pid, v in s.rss.items():
            if s.role.get(pid) == "agent":
                rss[pid] = max(rss.get(pid, 0.0), v)
    if rss:
        mb = [v / 2**20 for v in rss.values()]
        res.rss_med_mb = _median(mb)
        res.rss_max_mb = max(mb)
    for s in samples:
        if s.uss:
            res.uss_med_mb = _median([v / 2**20 for v in s.uss.values()])
            res.pss_med_mb = _median([v / 2**20 for v in s.pss.values()])
            break


# --------------------------------------------------------------------------- report


def _f(x: float | None, fmt: str, none: str = "-") -> str:
    return none if x is None else format(x, fmt)


HEADER = (f"{'N':>5} {'/proc':>5} {'procs':>5} {'topo':>4} {'sec':>3} {'mode':>8} {'conv':>4} "
          f"{'Tc s':>6} "
          f"{'sim/wall':>8} {'rate med/min':>12} {'lag95 s':>7} {'bcn/s':>5} {'lost%':>5} "
          f"{'miss/s':>6} "
          f"{'CPU% med/max':>13} {'RSS MB med/max':>14} {'USS/PSS':>9} {'world%':>6} "
          f"{'router%':>7} {'p50 ms':>6} {'p99 ms':>6} {'p99 max':>7} {'load1 s→e':>10} "
          f"{'other%':>6} {'realtime':>8}")


def row(r: RunResult) -> str:
    rt = "-" if r.speed != 1.0 else ("yes" if r.realtime else "NO")
    return (f"{r.n:>5} {r.per_process:>5} {r.processes:>5} {r.topology:>4} "
            f"{'tls' if r.security == 'secure' else 'tcp':>3} {r.mode:>8} "
            f"{'yes' if r.converged else 'NO':>4} {_f(r.tc_s, '6.1f'):>6} "
            f"{_f(r.sim_per_wall, '8.3f'):>8} "
            f"{_f(r.rate_median, '.2f') + '/' + _f(r.rate_min, '.2f'):>12} "
            f"{_f(r.lag_p95_s, '7.2f'):>7} {_f(r.beacons_per_s, '5.1f'):>5} "
            f"{_f(r.missed_beacons_pct, '5.2f'):>5} {_f(r.missed_odometry_per_s, '6.2f'):>6} "
            f"{_f(r.cpu_med, '.1f') + '/' + _f(r.cpu_max, '.1f'):>13} "
            f"{_f(r.rss_med_mb, '.1f') + '/' + _f(r.rss_max_mb, '.1f'):>14} "
            f"{_f(r.uss_med_mb, '.0f') + '/' + _f(r.pss_med_mb, '.0f'):>9} "
            f"{_f(r.world_cpu, '6.1f'):>6} {_f(r.router_cpu, '7.1f'):>7} "
            f"{_f(r.p50_ms, '6.2f'):>6} {_f(r.p99_ms, '6.2f'):>6} "
            f"{_f(r.p99_worst_ms, '7.2f'):>7} "
            f"{f'{r.load_start:.2f}→{r.load_end:.2f}':>10} {_f(r.other_busy_pct, '6.0f'):>6} "
            f"{rt:>8}")


def verdicts(ladder: list[RunResult], big: list[RunResult]) -> list[str]:
    out = []
    rt_ok = [r for r in ladder if r.realtime]
    at50 = [r for r in ladder if r.n >= TARGET_RT_N]
    best = max((r.n for r in rt_ok), default=0)
    if any(r.realtime for r in at50):
        out.append(f"target 1, {TARGET_RT_N} agent processes converge in real time: MET "
                   f"(largest one-process-per-agent swarm that kept real time: N = {best})")
    else:
        fig = "; ".join(f"N = {r.n}: converged {r.converged}, rate {_f(r.rate_median, '.2f')}"
                        f"x, lag p95 {_f(r.lag_p95_s, '.2f')} s, beacons "
                        f"{_f(r.beacons_per_s, '.1f')}/s of {BEACON_RATE_HZ:g}" for r in at50
                        ) or "not run"
        out.append(f"target 1, {TARGET_RT_N} agent processes converge in real time: NOT MET "
                   f"({fig}; largest that kept real time: N = {best})")
    rss = [r.rss_max_mb for r in ladder if r.rss_max_mb is not None]
    if rss:
        worst = max(rss)
        pss = [r.pss_med_mb for r in ladder if r.pss_med_mb is not None]
        out.append(f"target 2, RSS ≤ {TARGET_RSS_MB:g} MB per agent process: "
                   f"{'MET' if worst <= TARGET_RSS_MB else 'NOT MET'} (largest agent process "
                   f"RSS in the one-per-agent ladder {worst:.1f} MB"
                   + (f"; of which shared library pages are shared between processes: PSS "
                      f"≤ {max(pss):.0f} MB" if pss else "") + ")")
    at30 = [r for r in ladder if r.n == TARGET_P99_N and r.p99_ms is not None]
    if at30:
        figs = ", ".join(f"{r.p99_ms:.2f} ms (worst agent {r.p99_worst_ms:.2f} ms)"
                         for r in at30)
        ok = all(r.p99_ms <= TARGET_P99_MS for r in at30)
        out.append(f"target 3, p99 beacon latency ≤ {TARGET_P99_MS:g} ms with {TARGET_P99_N} "
                   f"agents: {'MET' if ok else 'NOT MET'} (median over agents of p99: {figs})")
    else:
        out.append(f"target 3, p99 beacon latency with {TARGET_P99_N} agents: not measured")
    conv = [r for r in big if r.converged]
    if conv:
        top = max(conv, key=lambda r: r.n)
        out.append(f"largest swarm that converged: N = {top.n} agents in {top.processes} "
                   f"process(es) of {top.per_process}, {top.mode}"
                   + (f" (real time {'held' if top.realtime else 'NOT held'})"
                      if top.speed == 1.0 else "")
                   + f", Tc = {_f(top.tc_s, '.1f')} s sim, {_f(top.run_wall_s, '.0f')} s wall")
    elif big:
        out.append("largest swarm that converged (several agents per process): none of "
                   + ", ".join(str(r.n) for r in big))
    return out


LEGEND = """\
columns: /proc agents per process; procs agent processes; mode 1x real time or lockstep;
  Tc s sim time of convergence; sim/wall over the steady state; rate med/min the world's
  Clock.rate; lag95 s p95 of (world t - agent status t); bcn/s beacons sent per agent per
  sim s; lost% beacons lost before the receive path (network, Zenoh, receive ring; median
  agent, % of those sent to it); miss/s odometry messages an agent missed per sim s (lost
  on the way or replaced before use; median agent); CPU% of one core per agent process
  over the steady state; RSS MB peak per agent process; USS/PSS MB median per agent
  process (one sample); sec tls (secure: mutual TLS and access control) or tcp
  (--insecure); world% the world's CPU; router% the star hub's CPU (rdv
  router; "-" in a mesh);
  p50/p99 ms median over agents of their median reported latency percentiles (publish ->
  neighbour table, wall clock); p99 max the worst agent; load1 s→e 1-min load average at
  start and end (includes this run's own processes); other% machine busy share (% of all
  cores) not due to this run or the bench, i.e. the other users of the machine."""


def print_report(ladder: list[RunResult], big: list[RunResult]) -> None:
    print(HEADER)
    if ladder:
        print("one process per agent, --speed 1 (real time):")
        for r in ladder:
            print(row(r))
    if big:
        print("several agents per process (--per-process):")
        for r in big:
            print(row(r))
    for r in [*ladder, *big]:
        if r.errors or not r.converged:
            print(f"  note N = {r.n} {r.mode}: {r.reason}"
                  + (f"; {'; '.join(r.errors)}" if r.errors else ""))
    print(LEGEND)
    for line in all_verdicts(ladder, big):
        print(line)


def _ratios(a: RunResult, b: RunResult) -> list[str]:
    figs = []
    for what, attr in (("CPU per agent", "cpu_med"), ("RSS", "rss_med_mb"),
                       ("router CPU", "router_cpu"), ("p50", "p50_ms"), ("p99", "p99_ms"),
                       ("sim/wall", "sim_per_wall")):
        x, y = getattr(a, attr), getattr(b, attr)
        if x and y is not None:
            figs.append(f"{what} {y / x:.2f}")
    return figs


def all_verdicts(ladder: list[RunResult], big: list[RunResult]) -> list[str]:
    """The targets per layout (topology, security), then mesh / star and secure /
    insecure ratios where both ran at one N."""
    layouts = list(dict.fromkeys((r.topology, r.security) for r in [*ladder, *big]))
    out = []
    for lay in layouts:
        lines = verdicts([r for r in ladder if (r.topology, r.security) == lay],
                         [r for r in big if (r.topology, r.security) == lay])
        out += [f"[{lay[0]}, {lay[1]}] {line}" for line in lines] if len(layouts) > 1 \
            else lines
    for n in sorted({r.n for r in ladder}):
        at = [r for r in ladder if r.n == n]
        star = [r for r in at if r.topology == "star" and r.security == "insecure"]
        mesh = [r for r in at if r.topology == "mesh"]
        if star and mesh:
            out.append(f"N = {n}, mesh / star, both insecure (same run of the bench): "
                       + ", ".join(_ratios(star[-1], mesh[-1])))
        sec = [r for r in at if r.topology == "star" and r.security == "secure"]
        if sec and star:
            out.append(_security_line(n, sec, star))
    return out


def _median(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def _security_line(n: int, sec: list[RunResult], star: list[RunResult]) -> str:
    """Secure against insecure at one N: the ratios of the last pair, and the CPU ratio
    of the medians over every pair (``--again`` runs a second pair in the other order);
    flagged when the machine's other load differed between the two sides, since a
    starved process uses less CPU and the ratio then measures the load, not TLS."""
    cs, ci = _median([r.cpu_med for r in sec]), _median([r.cpu_med for r in star])
    cpu = cs / ci if cs and ci else None
    met = cpu is not None and cpu <= TARGET_SECURITY_CPU
    verdict = ("" if cpu is None else
               f"; target 4, security costs ≤ {100 * (TARGET_SECURITY_CPU - 1):.0f} "
               f"% CPU per agent process: {'MET' if met else 'NOT MET'}"
               f" ({100 * (cpu - 1):+.0f} %, medians of {len(sec)} secure and {len(star)} "
               f"insecure runs)")
    os_, oi = _median([r.other_busy_pct for r in sec]), _median([r.other_busy_pct for r in star])
    noisy = ""
    if os_ is not None and oi is not None and abs(os_ - oi) > 10.0:
        noisy = (f"; NOT RELIABLE: the machine's other load was {os_:.0f} % (secure) "
                 f"against {oi:.0f} % (insecure)")
    return (f"N = {n}, secure / insecure, star (same run of the bench): "
            + ", ".join(_ratios(star[-1], sec[-1])) + f"; real time held: secure "
            f"{'yes' if sec[-1].realtime else 'NO'}, insecure "
            f"{'yes' if star[-1].realtime else 'NO'}" + verdict + noisy)


# --------------------------------------------------------------------------- main


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="ladder 10, 30; several per process: 100 only (a smoke run)")
    ap.add_argument("--ladder", default="10,30,50,80,120,160",
                    help="one-process-per-agent sizes, real time (stop at the first failure)")
    ap.add_argument("--again", default="",
                    help="ladder sizes to run a second time (e.g. 30,50 on a loaded machine)")
    ap.add_argument("--big", default="100,200,500",
                    help="swarm sizes with several agents per process")
    ap.add_argument("--big-lockstep-only", action="store_true",
                    help="several agents per process: lockstep only (skip the real-time try)")
    ap.add_argument("--big-realtime-only", action="store_true",
                    help="several agents per process: real time only, stop at the first failure")
    ap.add_argument("--per-process", type=int, default=100, metavar="P",
                    help="agents per process for --big (default 100)")
    ap.add_argument("--hold", type=float, default=5.0,
                    help="sim s the converged state is held in the ladder runs (default 5)")
    ap.add_argument("--warmup", type=float, default=1.0,
                    help="sim s excluded from the steady state (default 1)")
    ap.add_argument("--timeout", type=float, default=60.0,
                    help="sim s before a run gives up (default 60)")
    ap.add_argument("--lockstep-wall-budget", type=float, default=1200.0,
                    help="wall s allowed for one lockstep run (default 1200)")
    ap.add_argument("--seed", type=int, default=30)
    ap.add_argument("--topology", default="star",
                    help="rdv up hub layouts to run each ladder size in, e.g. star,mesh "
                         "(default star; the several-per-process runs use the first)")
    ap.add_argument("--security", default="secure",
                    help="run each ladder size secure (mutual TLS and access control, the "
                         "default), insecure (--insecure), or both: secure,insecure")
    ap.add_argument("--skip-ladder", action="store_true")
    ap.add_argument("--skip-big", action="store_true")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="write scenarios, logs and rdv up summaries here (default: a temp dir)")
    args = ap.parse_args()

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # SIGTERM, and SIGINT even where a background shell ignored it, stop the current run
    # cleanly (rdv up tears its children down) and print what was measured.
    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    ladder_ns = [10, 30] if args.quick else [int(x) for x in args.ladder.split(",") if x]
    again = {int(x) for x in args.again.split(",") if x}
    big_ns = [100] if args.quick else [int(x) for x in args.big.split(",") if x]
    topologies = [t.strip() for t in args.topology.split(",") if t.strip()]
    bad = [t for t in topologies if t not in ("star", "mesh")]
    if not topologies or bad:
        ap.error(f"--topology: each must be star or mesh, got {args.topology!r}")
    securities = [s.strip() for s in args.security.split(",") if s.strip()]
    if not securities or any(s not in ("secure", "insecure") for s in securities):
        ap.error(f"--security: each must be secure or insecure, got {args.security!r}")
    layouts = [(topo, sec) for topo in topologies for sec in securities
               if not (topo == "mesh" and sec == "secure")]
    if not layouts:
        ap.error("a mesh runs insecure only: add --security insecure")
    print(f"machine: {platform.platform()}, {os.cpu_count()} logical CPUs, "
          f"{psutil.virtual_memory().total / 2**30:.0f} GB, Python {platform.python_version()}; "
          f"load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"(the machine is shared: see load1 and other%)", flush=True)
    tmp = tempfile.TemporaryDirectory(prefix="bench_runtime-") if args.keep is None else None
    workdir = args.keep if args.keep is not None else Path(tmp.name)
    workdir.mkdir(parents=True, exist_ok=True)
    ladder: list[RunResult] = []
    big: list[RunResult] = []
    common = dict(warmup_s=args.warmup, seed=args.seed, workdir=workdir)
    big_common = dict(common, topology=layouts[0][0], security=layouts[0][1])
    try:
        if not args.skip_ladder:
            for n in ladder_ns:
                for k in range(2 if n in again else 1):
                    # the second time in the other order, so a drift in the machine's
                    # load does not fall on one side of each pair
                    for topo, sec in (layouts if k % 2 == 0 else layouts[::-1]):
                        r = run_one(n, 1, 1.0, timeout_s=args.timeout, hold_s=args.hold,
                                    wall_budget_s=120.0 + 1.5 * n + 3.0 * args.timeout,
                                    topology=topo, security=sec, **common)
                        ladder.append(r)
                if not any(r.realtime for r in ladder if r.n == n):
                    log(f"N = {n} did not keep real time: the ladder stops here")
                    break
        if not args.skip_big:
            rt_failed = args.big_lockstep_only
            for n in big_ns:
                p = min(args.per_process, n)
                r = None
                if not rt_failed:
                    r = run_one(n, p, 1.0, timeout_s=args.timeout, hold_s=1.0,
                                wall_budget_s=120.0 + 0.2 * n + 3.0 * args.timeout, **big_common)
                    big.append(r)
                    rt_failed = not r.realtime
                    if rt_failed and args.big_realtime_only:
                        log(f"N = {n} did not keep real time: stopping here")
                        break
                if r is None or not r.realtime:
                    r = run_one(n, p, 0.0, timeout_s=args.timeout, hold_s=1.0,
                                wall_budget_s=args.lockstep_wall_budget, **big_common)
                    big.append(r)
                    if not r.converged:
                        log(f"N = {n} did not converge in lockstep: stopping here")
                        break
    except KeyboardInterrupt:
        log("interrupted: reporting what was measured")
    print_report(ladder, big)
    if args.json is not None:
        args.json.write_text(json.dumps({
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
            "ladder": [asdict(r) for r in ladder], "big": [asdict(r) for r in big],
            "verdicts": all_verdicts(ladder, big)}, indent=2) + "\n")
        log(f"wrote {args.json}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
