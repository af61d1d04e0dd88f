"""How much of a second core this machine gives right now: a compute-only loop
(no memory traffic) on one thread, then the same work twice on two threads.

    python benchmarks/core_scaling.py [--pairs 8]

2.0 means two full cores; on a shared host the second vCPU is often less.  Run it
next to a two-thread benchmark to tell the code's scaling from the machine's.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba
import numpy as np
from numba import prange

import millsim.config  # noqa: F401  (the project's threading layer)


@numba.njit(cache=True)
def _unit(reps):
    s = 0.0
    for _ in range(reps):
        s = s * 0.999999 + 1.0 / (1.0 + s * s)
    return s


@numba.njit(parallel=True, cache=True)
def _two_units(out, reps):
    for c in prange(2):
        out[c] = _unit(reps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--reps", type=int, default=20_000_000)
    args = ap.parse_args()
    numba.set_num_threads(2)
    out = np.zeros(2)
    _unit(10)
    _two_units(out, 10)
    ratios = []
    for _ in range(args.pairs):
        t = time.perf_counter()
        _unit(args.reps)
        one = time.perf_counter() - t
        t = time.perf_counter()
        _two_units(out, args.reps)
        two = time.perf_counter() - t
        ratios.append(2 * one / two)
        print(
            f"one unit on 1 thread {one * 1e3:.0f} ms, two units on 2 threads "
            f"{two * 1e3:.0f} ms: {2 * one / two:.2f} cores"
        )
    print(
        f"median {statistics.median(ratios):.2f} cores (range {min(ratios):.2f}-{max(ratios):.2f})"
    )


if __name__ == "__main__":
    main()
