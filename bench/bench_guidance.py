"""Benchmark of the whole-swarm guidance step (eqs. 3-4) and of full runs to convergence.

    .venv/bin/python bench/bench_guidance.py            # the table in the README
    .venv/bin/python bench/bench_guidance.py --quick    # a smoke run

For N ∈ {200, 2400, 10 000, 100 000}, L ∈ {1, 5} and ε = 1 m it times one whole-swarm
guidance step of :func:`rdv.math.guidance.swarm_guidance`, side by side in the same run with
a dense O(N²) NumPy version of the same step (full distance matrix, one vectorised
selection per row), and prints the median of several repeats and the ratio. The dense
version is skipped where its N × N matrices would not fit in memory. It then times full
runs to convergence (``rdv.sim.core.run``), including the fig11 setting (N = 2400, L = 1,
ε = 1 in the 30 m box) against its 60 s target.

Start positions are uniform at the density of the paper's table 1 (200 agents in
30 m × 30 m, i.e. a box of side 30·√(N/200) m) unless stated otherwise; one row repeats
N = 100 000 in the 30 m box itself (a hundred agents per square metre), the worst case.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from rdv.math.guidance import swarm_guidance
from rdv.sim.core import SimConfig, run


def dense_step(X: np.ndarray, eps: float, L: int) -> np.ndarray:
    """The same step with an N × N distance matrix: the O(N²) baseline."""
    n = X.shape[0]
    diff = X[None, :, :] - X[:, None, :]
    D = np.sqrt((diff * diff).sum(axis=-1))
    outside = D > eps if eps > 0 else np.ones_like(D, dtype=bool)
    top = D.max(axis=1, keepdims=True)
    score = np.where(outside, D, 2.0 * top + 1.0 - D)   # outside nearest first, then farthest
    np.fill_diagonal(score, np.inf)
    L = min(L, n - 1)
    pick = np.argpartition(score, L - 1, axis=1)[:, :L]
    return (X[pick] - X[:, None, :]).sum(axis=1)


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def box_for(n: int) -> float:
    return 30.0 * float(np.sqrt(n / 200.0))


def bench_steps(Ns, Ls, repeats: int, mem_limit_gb: float) -> list[dict]:
    rows = []
    rng = np.random.default_rng(0)
    cases = [(n, L, box_for(n)) for n in Ns for L in Ls]
    cases.append((max(Ns), 1, 30.0))
    swarm_guidance(rng.uniform(0, 10, (5000, 2)), 1.0, 2)  # compile / load the kernels
    for n, L, box in cases:
        X = rng.uniform(0.0, box, (n, 2))
        fast = median_time(lambda X=X, L=L: swarm_guidance(X, 1.0, L), repeats)
        dense_gb = n * n * 8 * 6 / 1e9   # diff (2 planes), D, score, mask, argpartition
        dense = None
        if dense_gb <= mem_limit_gb:
            uc = swarm_guidance(X, 1.0, L).uc
            assert np.allclose(dense_step(X, 1.0, L), uc, atol=1e-9), "baseline disagrees"
            dense = median_time(lambda X=X, L=L: dense_step(X, 1.0, L),
                                max(1, repeats if n <= 2400 else 2))
        rows.append(dict(N=n, L=L, box=box, fast=fast, dense=dense, dense_gb=dense_gb))
        ratio = f"{dense / fast:7.1f}×" if dense else f"  n/a (dense needs {dense_gb:.0f} GB)"
        print(f"  N = {n:>6}  L = {L}  box {box:7.1f} m   step {fast * 1e3:9.2f} ms   "
              f"dense {'' if dense is None else f'{dense * 1e3:9.1f} ms'}   {ratio}",
              flush=True)
    return rows


def bench_runs(cases) -> list[dict]:
    rows = []
    for n, L, box, label in cases:
        cfg = SimConfig(n_agents=n, box_m=box, eps_m=1.0, L=L, seed=1, max_steps=40_000)
        t0 = time.perf_counter()
        r = run(cfg)
        wall = time.perf_counter() - t0
        rows.append(dict(N=n, L=L, box=box, wall=wall, steps=r.steps, converged=r.converged,
                         label=label))
        print(f"  {label:22s} N = {n:>6}  L = {L}  box {box:6.1f} m   "
              f"{'converged' if r.converged else 'NOT converged'} in {r.steps} steps   "
              f"{wall:7.1f} s wall  ({wall / max(r.steps, 1) * 1e3:.1f} ms/step)", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes only (smoke run)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mem-limit-gb", type=float, default=8.0,
                    help="skip the dense baseline where it would need more memory")
    ap.add_argument("--runs-up-to", type=int, default=10_000,
                    help="largest N for full runs to convergence")
    args = ap.parse_args()
    print(f"machine: {platform.platform()}, {os.cpu_count()} logical CPUs, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    Ns = [200, 2400] if args.quick else [200, 2400, 10_000, 100_000]
    print("one whole-swarm guidance step, ε = 1 m (median of repeats):")
    bench_steps(Ns, [1, 5], 3 if args.quick else args.repeats, args.mem_limit_gb)
    print("full runs to convergence (dt = 0.02 s, δ = 0.1 m, Euler):")
    runs = [(2400, 1, 30.0, "fig11 (target < 60 s)")]
    runs += [(n, L, box_for(n), "table-1 density") for n in Ns if n <= args.runs_up_to
             for L in (1, 5)]
    if args.quick:
        runs = [(600, 1, 30.0, "fig11 --quick size")]
    bench_runs(runs)


if __name__ == "__main__":
    main()
