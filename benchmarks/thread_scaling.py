"""Force evaluation on one thread against two, interleaved, on the settled bed.

    python benchmarks/thread_scaling.py [--n 10000] [--pairs 8] [--reps 20]

Times ``integrators.forces_at`` (the serial loop for one thread, the race-free
parallel one for two) on the bed of ``bench_engine.py``, alternating, and prints
each pair and the median speed-up: how well the force loop alone scales, apart
from the update loops and the parallel regions of a whole step.
"""

from __future__ import annotations

import argparse
import statistics

import numba
import numpy as np
from bench_engine import packing, settled_bed
from profile_step import repeat_forces_at, timed

import millsim.engine.integrators as integ
from millsim.contact.forces import N_CACHE_PAIR, N_CACHE_WALL


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--reps", type=int, default=20)
    args = ap.parse_args()
    sim = packing(args.n, "velocity-verlet")
    z = np.load(settled_bed(args.n))
    for k in ("x", "v", "w"):
        getattr(sim.state, k)[:] = z[k]
    sim.advance(200)
    s = sim.state
    n = sim.n_particles

    def run(nt: int) -> float:
        numba.set_num_threads(nt)
        bufs = integ.thread_buffers(
            nt,
            n,
            sim.outputs.wall_torque.shape[0],
            sim.outputs.rates.shape[0],
            sim.outputs.imp_pend.shape[1],
            sim.outputs.seg_rate.shape[0],
            0,
        )
        a = (
            sim.time,
            sim.time,
            *sim.force_args(s.x, s.v, s.w, s.a, s.al, sim.outputs.pstat[:0]),
            bufs,
            np.ones(n, np.bool_),
            False,
            np.empty((0, N_CACHE_PAIR)),
            np.empty((0, N_CACHE_WALL)),
        )
        return timed(lambda: repeat_forces_at(args.reps, *a), 5) / args.reps

    run(1)
    run(2)
    ratios = []
    for _ in range(args.pairs):
        one, two = run(1), run(2)
        ratios.append(one / two)
        print(
            f"force evaluation: 1 thread {one:.0f} us, 2 threads {two:.0f} us, "
            f"speed-up {one / two:.2f}"
        )
    print(
        f"median speed-up {statistics.median(ratios):.2f} "
        f"(range {min(ratios):.2f}-{max(ratios):.2f}); N = {n}"
    )


if __name__ == "__main__":
    main()
