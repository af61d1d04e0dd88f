"""The cost of a particle-step at 10⁶ particles against 10⁴, measured in pairs.

    python benchmarks/bench_scale.py [--sizes 10000 1000000] [--rounds 9] [--steps 2e7]
                                     [--threads 1] [--integrator velocity-verlet]

The settled beds of ``bench_engine.py`` (cached in $MILLSIM_CACHE), each run as a user's
run would (the engine's own defaults: ``reorder_every = "auto"``), timed alternately in
the same process for ``--steps`` particle-steps each: the machine's speed drifts over
tens of seconds, so the ratio of two separate runs' medians cannot resolve 5 %, the
median of the per-round ratios can.  Prints each size's median particle-steps/s and
the median ratio of the cost per particle-step, largest size over smallest (issue 18
asks ≤ 1.25).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import bench_engine
import numpy as np


def settled(n: int, integrator: str, threads: int):
    sim = bench_engine.packing(n, integrator)
    z = np.load(bench_engine.settled_bed(n))
    for k in ("x", "v", "w"):
        getattr(sim.state, k)[:] = z[k]
    sim.settings.threads = threads
    sim.advance(200 if n < bench_engine.TILED_FROM else 20)  # the springs build up again
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs=2, default=[10000, 1000000])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--steps", type=float, default=2e7, help="particle-steps per timed run")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--integrator", default="velocity-verlet")
    args = ap.parse_args()
    sims = {n: settled(n, args.integrator, args.threads) for n in args.sizes}
    rates: dict[int, list[float]] = {n: [] for n in args.sizes}
    ratios = []
    for _ in range(args.rounds):
        for n, sim in sims.items():
            steps = max(5, round(args.steps / n))
            t = time.perf_counter()
            sim.advance(steps)
            rates[n].append(n * steps / (time.perf_counter() - t))
        small, large = args.sizes
        ratios.append(rates[small][-1] / rates[large][-1])
    print(
        f"{args.integrator}, {args.threads} thread(s), {args.rounds} rounds of "
        f"{args.steps:.0e} particle-steps a size; load average {os.getloadavg()[0]:.2f}"
    )
    for n in args.sizes:
        r = rates[n]
        print(
            f"N = {n:,}: median {statistics.median(r) / 1e6:.2f} M particle-steps/s "
            f"({min(r) / 1e6:.2f}–{max(r) / 1e6:.2f} M), {sims[n].listing.reorders} reorders"
        )
    print(
        f"cost per particle-step, {args.sizes[1]:,} / {args.sizes[0]:,}: median ratio "
        f"{statistics.median(ratios):.3f} (range {min(ratios):.3f}–{max(ratios):.3f})"
    )


if __name__ == "__main__":
    main()
