"""The particles' order in memory: throughput as built, shuffled, and Morton-ordered.

    python benchmarks/bench_order.py [--sizes 10000 1000000] [--rounds 5] [--steps 2e6]

The settled bed of ``bench_engine.py`` (built row by row: rows of up to 10⁴
particles at 10⁶) is timed with velocity Verlet on one thread in three orders,
alternating in the same run: as built, randomly shuffled (each particle's
neighbours anywhere in memory: a feed or a run of breakage that appends particles
comes to this), the shuffled bed after one ``Simulation.reorder`` along the
Morton curve (``engine.store.morton_order``), after one by the cell grid's rows
(``engine.store.row_order``, what ``simulation.reorder_every`` does every so many
rebuilds), and shuffled before the run starts (a scene given in a poor order: the
start sorts it by the cell rows when ``reorder_every`` is on).  Prints a Markdown
table with medians of particle-steps/s and their ratios to the bed as built; the cost
of one reorder is timed too.
"""

from __future__ import annotations

import argparse
import statistics
import time

import bench_engine
import numpy as np

from millsim.engine.store import morton_order, row_order


def bed(n: int, order: str):
    sim = bench_engine.packing(n, "velocity-verlet", 1)
    z = np.load(bench_engine.settled_bed(n))
    for k in ("x", "v", "w"):
        getattr(sim.state, k)[:] = z[k]
    sim.settings.threads = 1
    if order == "start":  # given shuffled, as a user's scene may be: the start sorts it
        perm = np.random.default_rng(0).permutation(n)
        for k in sim.state.PER_PARTICLE:
            setattr(sim.state, k, getattr(sim.state, k)[perm].copy())
        sim.advance(1)
        sim.settings.reorder_every = 0
        sim.advance(5)
        return sim, 0.0
    sim.settings.reorder_every = 0
    sim.advance(1)
    cost = 0.0
    if order != "built":
        sim.reorder(np.random.default_rng(0).permutation(n))
    if order in ("morton", "rows"):
        t = time.perf_counter()
        sort = morton_order if order == "morton" else row_order
        sim.reorder(sort(sim.state.x, sim.wall_grid_cell()))
        cost = time.perf_counter() - t
    sim.advance(5)
    return sim, cost


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 1000000])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=float, default=2e6, help="particle-steps per timed run")
    args = ap.parse_args()
    orders = ("built", "shuffled", "morton", "rows", "start")
    print(
        "| N | as built [M p-steps/s] | shuffled | Morton-ordered | cell rows | shuffled "
        "before the start | one reorder [ms] (Morton, rows) |"
    )
    print("|---|---|---|---|---|---|---|")
    for n in args.sizes:
        sims = {o: bed(n, o) for o in orders}
        steps = max(5, round(args.steps / n))
        rates: dict[str, list[float]] = {o: [] for o in orders}
        for _ in range(args.rounds):
            for o in orders:
                sim = sims[o][0]
                t = time.perf_counter()
                sim.advance(steps)
                rates[o].append(n * steps / (time.perf_counter() - t) / 1e6)
        med = {o: statistics.median(rates[o]) for o in orders}
        base = med["built"]
        print(
            f"| {n:.0e} | {base:.2f} | {med['shuffled']:.2f} ({med['shuffled'] / base:.2f}x) "
            f"| {med['morton']:.2f} ({med['morton'] / base:.2f}x) "
            f"| {med['rows']:.2f} ({med['rows'] / base:.2f}x) "
            f"| {med['start']:.2f} ({med['start'] / base:.2f}x) "
            f"| {1e3 * sims['morton'][1]:.1f}, {1e3 * sims['rows'][1]:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
