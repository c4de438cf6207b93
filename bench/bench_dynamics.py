"""Whole-swarm simulator cost: double integrators (NADF) vs single integrators.

Both run the same priority protocol (eq. 4, ε = 1 m, L = 1) on the same N uniform random
starts for the same number of steps; runs alternate (single, double, single, ...) so both
see the same machine state, and the medians of the per-step wall time are compared.
Target: double ≤ 2 × single at N = 2400.

    .venv/bin/python bench/bench_dynamics.py [--agents 2400] [--steps 100] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from rdv.sim.core import SimConfig, initial_positions, run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=2400)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--box", type=float, default=100.0)
    args = ap.parse_args(argv)

    common = dict(n_agents=args.agents, box_m=args.box, eps_m=1.0, L=1, dt_s=0.005,
                  delta_m=1e-9, max_steps=args.steps, stall_window_s=0.0, seed=7)
    configs = {"single": SimConfig(dynamics="single_integrator", **common),
               "double": SimConfig(dynamics="double_integrator", b=2.0, Kd=150.0, **common)}
    X0 = initial_positions(configs["single"])
    run(configs["single"], X0)                       # warm-up (imports, compiled kernels)
    per_step: dict[str, list[float]] = {k: [] for k in configs}
    for _ in range(args.repeats):
        for name, cfg in configs.items():
            t0 = time.perf_counter()
            r = run(cfg, X0)
            per_step[name].append((time.perf_counter() - t0) / max(1, r.steps))
    med = {k: statistics.median(v) for k, v in per_step.items()}
    print(f"N = {args.agents}, {args.steps} steps × {args.repeats} runs each, "
          f"nearest-neighbour protocol ε = 1 m, L = 1")
    for k, v in per_step.items():
        print(f"  {k:6s}: median {med[k] * 1e3:7.2f} ms/step   "
              f"(runs: {', '.join(f'{x * 1e3:.2f}' for x in v)})")
    ratio = med["double"] / med["single"]
    print(f"  ratio double / single = {ratio:.2f} (target ≤ 2)")
    return 0 if ratio <= 2.0 else 1


if __name__ == "__main__":
    sys.exit(main())
