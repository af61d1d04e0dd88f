"""Lab mill throughput: wall seconds per simulated second, both integrators.

    python benchmarks/bench_mill.py [--repeats 5] [--seconds 1.0]

examples/lab_mill.toml (D = 0.5 m, 8 lifters, J = 0.3, 157 balls of 20 mm, softened
steel E = 2 GPa): settle (cached), run the start-up ramp, then time ``--seconds`` of
rotation; the integrators alternate, medians of ``--repeats``.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import time
from pathlib import Path

import millsim

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "lab_mill.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()
    sims = {}
    for integ in ("velocity-verlet", "newmark-iterative"):
        scn = millsim.load_scenario(EXAMPLE)
        scn.simulation.integrator = integ
        sim = millsim.Simulation(scn, observers=[])
        sim.advance(round(0.3 / sim.dt))  # start-up ramp (0.2 s) and compilation
        sims[integ] = sim
    print(f"load average {os.getloadavg()[0]:.2f}; {sims['velocity-verlet'].n_particles} balls, "
          f"dt = {sims['velocity-verlet'].dt:.3g} s")
    print("\n| case | integrator | wall s per simulated s (median) | min–max | "
          "particle-steps/s | force evals/step |")
    print("|---|---|---|---|---|---|")
    times: dict[str, list[float]] = {k: [] for k in sims}
    evals: dict[str, float] = {}
    for _ in range(args.repeats):
        for k, base in sims.items():
            sim = copy.deepcopy(base)
            n = round(args.seconds / sim.dt)
            e0 = sim.stats[0]
            t = time.perf_counter()
            sim.advance(n)
            times[k].append((time.perf_counter() - t) / args.seconds)
            evals[k] = (sim.stats[0] - e0) / n
    for k, ts in times.items():
        sim = sims[k]
        med = statistics.median(ts)
        rate = sim.n_particles * args.seconds / sim.dt / med / args.seconds
        print(f"| lab mill, 75 % critical | {k} | {med:.2f} | {min(ts):.2f}–{max(ts):.2f} | "
              f"{rate / 1e6:.2f} M | {evals[k]:.2f} |")
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
